"""`estimate eval --labels`: labelled bands seen (ranged or unranged) and ranged, counted apart.

The hand-made cases use a 200 x 100 frame and rectangles with half-integer
corners (pixel-centre coordinates), so each holds a known block of pixel
centres: ``x 9.5..59.5, y 29.5..49.5`` is columns 10-59 and rows 30-49, 50 x 20
pixels. Expected values are counted from those rectangles, not taken from the
code.
"""

import json

import numpy as np
import pytest
from PIL import Image

from conftest import REPO, run_cli
from estimator.cli import app
from estimator.evaluate import (
    MIN_RANGEABLE_COLUMNS,
    label_rangeable,
    merge_label_scores,
    read_jsonl,
    score_labels,
)
from sim.cli import app as synth_app

W, H = 200, 100
TRAIN = REPO / "fleet_configs" / "trains" / "TWL-EXAMPLE-A.yaml"


def rect(x0, x1, y0, y1):
    """A rectangle's outline in pixel-centre coordinates."""
    return [[x0, y0], [x1, y0], [x1, y1], [x0, y1]]


A = rect(9.5, 59.5, 29.5, 49.5)  # 1000 px, both edges in view: ranged in the results
B_INSIDE = rect(79.5, 129.5, 29.5, 49.5)  # 1000 px, both edges in view: only an unranged band
B_CUT = rect(79.5, 129.5, -0.5, 19.5)  # 1000 px, reaching the top row on every column: cannot be ranged
C = rect(149.5, 189.5, 29.5, 49.5)  # 800 px, both edges in view: missed
FALSE = rect(9.5, 59.5, 69.5, 89.5)  # 1000 px, on no label


def write_labels(root, polygons, name="frame_0000"):
    """A YOLO folder with one W x H frame labelled with ``polygons`` (pixel-centre coordinates)."""
    (root / "images" / "val").mkdir(parents=True)
    (root / "labels" / "val").mkdir(parents=True)
    Image.new("RGB", (W, H)).save(root / "images" / "val" / f"{name}.png")
    lines = []
    for poly in polygons:
        xy = [f"{(x + 0.5) / W:.6f} {(y + 0.5) / H:.6f}" for x, y in poly]
        lines.append("0 " + " ".join(xy))
    (root / "labels" / "val" / f"{name}.txt").write_text("\n".join(lines) + "\n")
    return root


def frame(detections, unranged, name="frame_0000"):
    """One frame of `estimate run`'s results (only what the labels' scores read)."""
    return {"frame": 0, "source": f"footage/{name}.png", "time_s": None,
            "detections": [{"id": k, "score": 0.9 - 0.05 * k, "polygon": p, "range_m": 30.0, "samples": []}
                           for k, p in enumerate(detections)],
            "unranged": [{"id": len(detections) + k, "score": 0.8, "polygon": p, "reason": "top edge out of view"}
                         for k, p in enumerate(unranged)],
            "warnings": []}


def test_a_band_only_in_unranged_is_seen_not_ranged(tmp_path):
    """3 rangeable labels: one ranged, one only unranged, one missed; and one ranged band on no label."""
    root = write_labels(tmp_path / "yolo", [A, B_INSIDE, C])
    s = score_labels(root, [frame([A, FALSE], [B_INSIDE])])
    assert s["labelled_bands"] == 3
    assert s["seen_bands"] == 2 and s["recall_seen"] == pytest.approx(2 / 3)  # ranged-only counting gives 1/3
    assert s["rangeable_bands"] == 3
    assert s["ranged_bands"] == 1 and s["recall_ranged"] == pytest.approx(1 / 3)
    assert s["ranged_bands_all"] == 1 and s["ranged_share_all"] == pytest.approx(1 / 3)
    assert s["false_positives"] == 1 and s["fragments"] == 0
    assert "recall" not in s and "truth_bands" not in s  # the ambiguous names are gone


def test_a_label_cut_by_the_top_border_is_not_rangeable(tmp_path):
    """The near car's far end (top edge out of view) is seen, and left out of the ranged recall's denominator."""
    root = write_labels(tmp_path / "yolo", [A, B_CUT, C])
    s = score_labels(root, [frame([A], [B_CUT, FALSE])])  # the false band is an unranged one this time
    assert s["labelled_bands"] == 3
    assert s["seen_bands"] == 2 and s["recall_seen"] == pytest.approx(2 / 3)
    assert s["rangeable_bands"] == 2  # A and C
    assert s["ranged_bands"] == 1 and s["recall_ranged"] == pytest.approx(1 / 2)
    assert s["ranged_share_all"] == pytest.approx(1 / 3)
    assert s["false_positives"] == 1  # an unranged band on no label is a false positive too


def test_segmentation_scores_count_ranged_and_unranged_outlines(tmp_path):
    """MIoU and MPA from one confusion matrix of the ranged and unranged outlines against the labels."""
    root = write_labels(tmp_path / "yolo", [A, B_INSIDE, C])
    s = score_labels(root, [frame([A, FALSE], [B_INSIDE])])
    # labels 1000 + 1000 + 800 = 2800 px; outlines A, FALSE, B 3000 px; on labels: A and B, 2000 px
    band_tp, band_fn, band_fp = 2000, 800, 1000
    bg_tp = W * H - band_tp - band_fn - band_fp
    iou_band = band_tp / (band_tp + band_fn + band_fp)
    iou_bg = bg_tp / (bg_tp + band_fn + band_fp)
    assert s["iou_band"] == pytest.approx(iou_band) and s["iou_background"] == pytest.approx(iou_bg)
    assert s["miou"] == pytest.approx((iou_band + iou_bg) / 2)
    assert s["mpa"] == pytest.approx((band_tp / 2800 + bg_tp / (bg_tp + band_fp)) / 2)
    # mask AP50 over the 3 rangeable labels: A (score 0.9) right, FALSE (0.85) wrong, B (0.8) right
    assert s["mask_ap50"] == pytest.approx(1 / 3 * 1.0 + 1 / 3 * 2 / 3)


def test_a_frame_without_results_misses_every_label(tmp_path):
    root = write_labels(tmp_path / "yolo", [A, B_INSIDE])
    s = score_labels(root, [frame([A], [], name="frame_0099")])
    assert s["frames_without_results"] == 1
    assert s["labelled_bands"] == 2 and s["seen_bands"] == 0 and s["recall_seen"] == 0.0
    assert s["false_positives"] == 0


def test_rangeable_needs_min_columns_clear_of_the_top_and_bottom_rows():
    """Columns whose band pixels reach row 0 or the last row have an edge out of view; the others count."""
    mask = np.zeros((20, 30), bool)
    mask[0:6, 0:24] = True  # cut by the top border
    mask[2:6, 24:30] = True  # 6 columns with both edges in view
    assert MIN_RANGEABLE_COLUMNS == 6
    assert label_rangeable(mask)
    mask[0, 24] = True  # 5 left
    assert not label_rangeable(mask)
    bottom = np.zeros((20, 30), bool)
    bottom[10:20, 3:13] = True  # 10 columns, all reaching the last row
    assert not label_rangeable(bottom)
    bottom[10:19, 3:9] = True  # 6 of them lifted off it
    bottom[19, 3:9] = False
    assert label_rangeable(bottom)
    side = np.zeros((20, 30), bool)
    side[5:10, 0:6] = True  # cut by the left border only: its 6 columns have both edges
    assert label_rangeable(side)


def test_both_options_take_instances_from_the_labels_and_samples_from_the_truth():
    truth = {"scene": "s", "frames": 2, "samples": 40, "rmse_m": 0.1, "coverage": 0.9, "truth_bands": 4,
             "found_bands": 2, "recall": 0.5, "false_positives": 3, "miou": 0.7}
    labels = {"scene": "yolo", "frames": 3, "frames_without_results": 1, "samples": 0, "labelled_bands": 5,
              "seen_bands": 5, "recall_seen": 1.0, "recall_ranged": 0.75, "false_positives": 0, "miou": 0.9}
    m = merge_label_scores(truth, labels)
    # the scene and its frames are the truth's (the ranges' denominators), the labels' beside them
    assert (m["scene"], m["frames"], m["labels_frames"], m["labels_frames_without_results"]) == ("s", 2, 3, 1)
    assert "frames_without_results" not in m
    # labels alone: their own scene and frames
    alone = merge_label_scores({}, labels)
    assert (alone["scene"], alone["frames"], alone["frames_without_results"]) == ("yolo", 3, 1)
    assert "labels_frames" not in alone and "samples" not in alone
    assert m["samples"] == 40 and m["rmse_m"] == 0.1 and m["coverage"] == 0.9
    assert m["recall_seen"] == 1.0 and m["false_positives"] == 0 and m["miou"] == 0.9
    assert not {"recall", "truth_bands", "found_bands"} & set(m)


def test_the_command_names_both_recalls(tmp_path):
    root = write_labels(tmp_path / "yolo", [A, B_CUT, C])
    res = tmp_path / "r.jsonl"
    res.write_text(json.dumps(frame([A, FALSE], [B_CUT])) + "\n")
    r = run_cli(app, "estimate", ["eval", str(res), "--labels", str(root), "--json"])
    assert r.exit_code == 0, r.stderr
    s = json.loads(r.stdout)
    assert (s["recall_seen"], s["recall_ranged"], s["false_positives"]) == (pytest.approx(2 / 3), 0.5, 1)
    human = run_cli(app, "estimate", ["eval", str(res), "--labels", str(root)])
    assert human.exit_code == 0, human.stderr
    lines = {ln.split()[0]: ln for ln in human.stdout.splitlines() + human.stderr.splitlines() if ln.strip()}
    assert "0.6667" in lines["recall_seen"] and "ranged or an unranged band" in lines["recall_seen"]
    assert "0.5000" in lines["recall_ranged"] and "rangeable" in lines["recall_ranged"]


def test_a_rendered_glare_scene_counts_the_near_car_as_seen(tmp_path):
    """The issue's case: the near car of each glare frame, its top edge out of view, is in `unranged`."""
    data, res = tmp_path / "scene", tmp_path / "r.jsonl"
    synth = run_cli(synth_app, "synth", ["scene", "--preset", "glare", "--frames", "3", "--format", "yolo",
                                         "--train-config", str(TRAIN), "--out", str(data)])
    assert synth.exit_code == 0, synth.stderr
    ran = run_cli(app, "estimate", ["run", *(str(p) for p in sorted(data.glob("images/*"))),
                                    "--train-config", str(TRAIN), "--out", str(res), "--workers", "1"])
    assert ran.exit_code == 0, ran.stderr
    results = read_jsonl(res)
    n_unranged = sum(len(r["unranged"]) for r in results)
    assert n_unranged >= 3  # a near car in each frame
    # the renderer's own truth: which bands have both edges in view on enough columns
    truth = read_jsonl(data / "truth.jsonl")
    n_bands = sum(len(t["instances"]) for t in truth)
    n_rangeable = sum(sum(c["edges_visible"] for c in b["columns"]) >= MIN_RANGEABLE_COLUMNS
                      for t in truth for b in t["instances"])
    r = run_cli(app, "estimate", ["eval", str(res), "--labels", str(data), "--json"])
    assert r.exit_code == 0, r.stderr
    s = json.loads(r.stdout)
    assert s["labelled_bands"] == n_bands
    assert s["rangeable_bands"] == n_rangeable < n_bands  # the labels' rule agrees with the renderer's columns
    assert s["seen_bands"] == n_bands  # every car seen: ranged-only counting gives n_bands - n_unranged
    assert s["recall_ranged"] == 1.0
    assert s["ranged_share_all"] == pytest.approx((n_bands - n_unranged) / n_bands)
    assert s["false_positives"] == 0
