"""``estimate eval``'s scores (``estimator.evaluate.score_scene``) on a truth file and results built by hand.

Every expected number is worked out here from the errors and rectangles put
in: the truth bands are painted rectangles in a 200 x 100 mask, the
detections rectangles (their polygons hold the same pixel centres), and each
sample's range is the true range of its ray plus a chosen error. The true
range comes from a closed form of docs/conventions.md (a pinhole camera
pitched down by ``PITCH`` without roll: the ray through pixel (u, v) is, in
the level frame, ``(x, cos p y + sin p, cos p - sin p y)`` with
``x = (u - cx) / fx``, ``y = (v - cy) / fy``; the side ``Z = Z_SIDE`` is met
at the horizontal distance ``Z_SIDE |(X, Z)| / Z``), not from the scorer's
own ray code.
"""

import json

import cv2
import numpy as np
import pytest

from estimator.evaluate import score_scene

W, H = 200, 100
FX = FY = 500.0
CX, CY = 99.5, 49.5
PITCH_DEG = 8.0
Z_SIDE = 30.0  # the target's side: the line Z = 30 m (heading 90 deg: along +X)
SIDE = {"x_m": 0.0, "z_m": Z_SIDE, "heading_deg": 90.0}
CAMERA = {"image_size": [W, H], "fx": FX, "fy": FY, "cx": CX, "cy": CY, "dist": [0.0] * 5,
          "pitch_deg": PITCH_DEG, "roll_deg": 0.0}


def true_range(u, v):
    p = np.radians(PITCH_DEG)
    x, y = (np.asarray(u, float) - CX) / FX, (np.asarray(v, float) - CY) / FY
    z = np.cos(p) - np.sin(p) * y
    return Z_SIDE * np.hypot(x, z) / z


def rect_polygon(u0, u1, v0, v1):
    """The outline holding the pixel centres of columns u0..u1-1 and rows v0..v1-1."""
    return [[u0 - 0.4, v0 - 0.4], [u1 - 0.6, v0 - 0.4], [u1 - 0.6, v1 - 0.6], [u0 - 0.4, v1 - 0.6]]


def truth_band(mask_id, u0, u1, v0, v1, hidden=()):
    cols = [{"u": float(u), "v_top": v0 - 0.5, "v_bottom": v1 - 0.5, "range_m": float(true_range(u, (v0 + v1 - 1) / 2)),
             "edges_visible": u not in hidden} for u in range(u0, u1)]
    return {"car": mask_id - 1, "mask_id": mask_id, "polygon": rect_polygon(u0, u1, v0, v1), "clipped": bool(hidden),
            "side_line": SIDE, "columns": cols}


def detection(score, u0, u1, v0, v1, errors, sigma, sample_cols=None):
    """A detection over columns u0..u1-1, rows v0..v1-1; its samples' ranges are the truth's plus ``errors``."""
    cols = range(u0, u1) if sample_cols is None else sample_cols
    v_top, v_bottom = v0 - 0.3, v1 - 0.7  # the rows the ray goes through: their mid-height
    samples = [{"u": float(u), "v_top": v_top, "v_bottom": v_bottom,
                "range_m": float(true_range(u, (v_top + v_bottom) / 2) + e), "range_sigma_m": sigma,
                "x_m": 0.0, "z_m": 0.0} for u, e in zip(cols, errors, strict=True)]
    return {"id": 0, "score": score, "polygon": rect_polygon(u0, u1, v0, v1), "stock": "s", "window_height_m": 0.8,
            "range_m": float(np.median([s["range_m"] for s in samples])), "samples": samples}


def write_truth(root, frames):
    """``frames``: [(file, [(band, (u0, u1, v0, v1)), ...]), ...]; masks painted with the bands' ids."""
    (root / "masks").mkdir(parents=True)
    with open(root / "truth.jsonl", "w") as f:
        for file, bands in frames:
            mask = np.zeros((H, W), np.uint8)
            for band, (u0, u1, v0, v1) in bands:
                mask[v0:v1, u0:u1] = band["mask_id"]
            name = f"masks/{file.replace('.png', '_mask.png')}"
            cv2.imwrite(str(root / name), mask)
            f.write(json.dumps({"file": file, "camera": CAMERA, "mask": name,
                                "instances": [b for b, _ in bands]}) + "\n")


# the scene, frame by frame (rectangles as u0, u1, v0, v1: columns u0..u1-1, rows v0..v1-1)
A = (110, 150, 40, 60)  # columns 140-149 hidden by an occluder
B = (20, 60, 30, 50)
C = (100, 120, 60, 80)
D = (150, 160, 10, 30)  # columns 155-159 hidden: 5 in view, too few to range, not counted for recall
E = (30, 40, 70, 90)
D0, D1, D2 = (110, 145, 40, 60), (20, 50, 30, 50), (52, 58, 30, 50)  # on A (matches), on B (matches), on B (a piece)
D0_COLS = range(115, 145)  # D0's samples: 25 on A's columns in view, 5 on those hidden
D3, D4 = (170, 190, 5, 16), (55, 75, 30, 50)  # off every band; a quarter on B
E0 = [0.1] * 10 + [-0.3] * 10 + [0.2] * 10  # D0's errors, sigma 0.12
E1 = [0.05] * 30  # D1's, sigma 0.1
E2 = [-0.5] * 6  # D2's (the fragment's, scored against B), sigma 0.1


@pytest.fixture
def scene(tmp_path):
    write_truth(tmp_path, [
        ("frame_0000.png", [(truth_band(1, *A, hidden=range(140, 150)), A), (truth_band(2, *B), B)]),
        ("frame_0001.png", []),
        ("frame_0002.png", [(truth_band(1, *C), C), (truth_band(2, *D, hidden=range(155, 160)), D)]),
        ("frame_0003.png", [(truth_band(1, *E), E)]),
    ])
    results = [
        {"frame": 0, "source": "/elsewhere/scene/frame_0000.png", "time_s": None, "warnings": [], "unranged": [],
         "detections": [detection(0.9, *D0, E0, 0.12, D0_COLS), detection(0.8, *D1, E1, 0.1), detection(0.7, *D2, E2, 0.1),
                        detection(0.6, *D3, [500.0] * 20, 1.0),  # false positives' samples are not scored
                        detection(0.5, *D4, [500.0] * 20, 1.0)]},
        {"frame": 1, "source": "frame_0001.png", "time_s": None, "warnings": [], "unranged": [],
         "detections": [detection(0.4, 60, 80, 40, 60, [500.0] * 20, 1.0)]},
        # C only seen (unranged): counts for the segmentation, not for recall
        {"frame": 2, "source": "frame_0002.png", "time_s": None, "warnings": [], "detections": [],
         "unranged": [{"id": 0, "score": 0.3, "polygon": rect_polygon(*C), "reason": "top edge out of view"}]},
        # frame 3 has no result: E is missed
    ]
    return tmp_path / "truth.jsonl", results


def test_range_errors_are_the_errors_put_in(scene):
    s = score_scene(*scene)
    # 66 samples: D0's (E0), D1's (E1) and the fragment D2's (E2)
    assert s["samples"] == 66 and s["frames"] == 4 and s["frames_without_results"] == 1
    # sum of squares 10 (0.01 + 0.09 + 0.04) + 30 0.0025 + 6 0.25 = 2.975; sum -1.5
    assert s["rmse_m"] == pytest.approx(np.sqrt(2.975 / 66), abs=1e-6)
    assert s["bias_m"] == pytest.approx(-1.5 / 66, abs=1e-6)
    # |e| sorted: 30 x 0.05, 10 x 0.1, 10 x 0.2, 10 x 0.3, 6 x 0.5: the 33rd and 34th are 0.1, from the 61st on 0.5
    assert s["median_abs_error_m"] == pytest.approx(0.1, abs=1e-6)
    assert s["p95_abs_error_m"] == pytest.approx(0.5, abs=1e-6)
    # within 2 sigma: D0's 0.1 and 0.2 (under 0.24), not its 0.3; all of D1's 0.05 (under 0.2); none of D2's 0.5
    assert s["within_2_sigma"] == pytest.approx(50 / 66)
    # a band's z is its mean error over sigma: D0 0, D1 0.5, D2 -5
    assert s["bands"] == 3
    assert s["band_z_rms"] == pytest.approx(np.sqrt((0.0 + 0.25 + 25.0) / 3), abs=1e-6)
    from scipy.stats import chi2  # honest sigmas: k z^2 is chi-square with k = 3 degrees of freedom

    assert s["band_z_rms_95"] == pytest.approx([np.sqrt(chi2.ppf(q, 3) / 3) for q in (0.025, 0.975)], rel=1e-6)


def test_instances_coverage_and_segmentation_are_counted_by_hand(scene):
    s = score_scene(*scene)
    # rangeable bands A, B, C, E (D has 5 columns in view); found by a detection: A (D0) and B (D1); C only unranged
    assert (s["truth_bands"], s["found_bands"], s["recall"]) == (4, 2, 0.5)
    # D2 is on B, which D1 matched: a fragment; D3 is off the bands, D4 a quarter on B, frame 1's is in an empty frame
    assert s["fragments"] == 1
    assert s["false_positives"] == 3 and s["false_positives_in_empty_frames"] == 1 and s["empty_frames"] == 1
    # visible truth columns: A 30 (10 hidden), B 40, C 20, D 5, E 10 = 105; sampled: by D0 25 (its samples on
    # hidden columns do not count), by D1 30 and D2 6 (D4's samples on B's columns 58-59 are a false positive's)
    assert s["coverage"] == pytest.approx(61 / 105)
    # pixels: the bands and the outlines (detections and unranged) painted here, frame by frame
    conf = np.zeros((2, 2))
    painted = {0: ([A, B], [D0, D1, D2, D3, D4]), 1: ([], [(60, 80, 40, 60)]), 2: ([C, D], [C]), 3: ([E], [])}
    for bands, outlines in painted.values():
        t, p = np.zeros((H, W), bool), np.zeros((H, W), bool)
        for u0, u1, v0, v1 in bands:
            t[v0:v1, u0:u1] = True
        for u0, u1, v0, v1 in outlines:
            p[v0:v1, u0:u1] = True
        conf += [[np.sum(~t & ~p), np.sum(~t & p)], [np.sum(t & ~p), np.sum(t & p)]]
    iou = [conf[k, k] / (conf[k].sum() + conf[:, k].sum() - conf[k, k]) for k in (0, 1)]
    assert s["miou"] == pytest.approx(np.mean(iou)) and s["iou_band"] == pytest.approx(iou[1])
    assert s["mpa"] == pytest.approx(np.mean([conf[k, k] / conf[k].sum() for k in (0, 1)]))
    # AP50 by score: 0.9 D0 hit, 0.8 D1 hit, 0.7-0.4 misses, 0.3 the unranged C hit; 4 rangeable bands:
    # recall 0.25 and 0.5 at precision 1, 0.75 at precision 3/7
    assert s["mask_ap50"] == pytest.approx(0.25 + 0.25 + 0.25 * 3 / 7)


def test_a_sample_off_by_a_known_amount_on_one_band(tmp_path):
    """One band, one detection, every sample 0.25 m long: RMSE and bias 0.25, every column covered."""
    write_truth(tmp_path, [("f.png", [(truth_band(1, *B), B)])])
    res = [{"frame": 0, "source": "f.png", "detections": [detection(1.0, *B, [0.25] * 40, 0.2)], "unranged": []}]
    s = score_scene(tmp_path / "truth.jsonl", res)
    assert s["rmse_m"] == pytest.approx(0.25, abs=1e-6) and s["bias_m"] == pytest.approx(0.25, abs=1e-6)
    assert s["median_abs_error_m"] == pytest.approx(0.25, abs=1e-6) and s["within_2_sigma"] == 1.0
    assert (s["coverage"], s["recall"], s["false_positives"], s["fragments"]) == (1.0, 1.0, 0, 0)
    assert s["miou"] == 1.0 and s["mpa"] == 1.0


def test_real_footage_truth_scores_each_sample_along_its_own_ray(tmp_path):
    """A side line per frame (X = 3 m, along Z): a sample in direction (1, 10) is 3 sqrt(101) m away."""
    (tmp_path / "truth.jsonl").write_text(json.dumps(
        {"file": "f0.jpg", "side_line": {"x_m": 3.0, "z_m": 0.0, "heading_deg": 0.0}}) + "\n")
    samples = [{"u": 0.0, "v_top": 0.0, "v_bottom": 1.0, "range_m": 3 * np.sqrt(101) + 0.2, "x_m": 1.0, "z_m": 10.0},
               {"u": 1.0, "v_top": 0.0, "v_bottom": 1.0, "range_m": 1.5 * np.sqrt(104) - 0.4, "x_m": 2.0, "z_m": 10.0}]
    res = [{"frame": 0, "source": "x/f0.jpg", "detections": [{"samples": samples, "polygon": []}], "unranged": []}]
    s = score_scene(tmp_path / "truth.jsonl", res)
    assert s["samples"] == 2
    assert s["rmse_m"] == pytest.approx(np.sqrt((0.04 + 0.16) / 2), abs=1e-9)
    assert s["bias_m"] == pytest.approx(-0.1, abs=1e-9)
    assert "within_2_sigma" not in s  # no sigmas given, none scored
