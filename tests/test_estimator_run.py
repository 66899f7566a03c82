"""The estimator end to end on rendered frames, and the `estimate` command."""

import json

import cv2
import numpy as np
import pytest
import yaml

from calib.config.files import load_train
from conftest import run_cli
from estimator.bandgeometry import Calibration
from estimator.cli import app
from estimator.evaluate import score_scene
from estimator.pipeline import Estimator, EstimatorSettings
from estimator.segment import ClassicalSegmenter, rasterize, split_instance
from estimator.stock import StockCandidate
from sim.dataset import write_scene
from sim.presets import preset_sequence
from sim.rig import default_rig
from sim.scene import Lighting, Scene, TrainGeometry
from sim.turnout import render_scene

RIG = default_rig(8.0)
GEOMETRY = TrainGeometry(window_height_m=0.793)
CAL = Calibration(RIG.camera, RIG.pitch_rad, RIG.roll_rad)
STOCK = (StockCandidate.exact("mtr-m-train-twl", GEOMETRY),)  # the renderer builds its cars exactly


def estimate(*args):
    return run_cli(app, "estimate", [str(a) for a in args])


@pytest.fixture(scope="module")
def scene_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("single-car")
    write_scene(out, RIG, GEOMETRY, "single-car", 3, np.random.default_rng(3), fmt="jpg")
    return out


@pytest.fixture
def train(fleet, fleet_dir):
    """A calibrated train whose camera is the renderer's default rig."""
    r = fleet("set", "TWL-EXAMPLE-A", "camera.dist=[-0.08, 0.25, 0.0, 0.0, 0.0]")
    assert r.exit_code == 0, r.stderr
    path = fleet_dir / "trains" / "TWL-EXAMPLE-A.yaml"
    new_id = load_train(path).model.camera.intrinsics_id
    assert fleet("set", "TWL-EXAMPLE-A", f"mounting.intrinsics_id={new_id}").exit_code == 0
    return path


def test_ranges_of_a_rendered_car_are_within_centimetres(scene_dir):
    est = Estimator(EstimatorSettings(CAL, STOCK), ClassicalSegmenter())
    results = []
    for f in sorted(scene_dir.glob("frame_*.jpg")):
        dets = est.process(cv2.imread(str(f))).detections
        assert len(dets) == 1
        results.append({"source": str(f), "detections": dets})
    s = score_scene(scene_dir / "truth.jsonl", results)
    assert s["recall"] == 1.0 and s["false_positives"] == 0
    assert s["coverage"] > 0.95
    assert s["rmse_m"] < 0.15 and abs(s["bias_m"]) < 0.05
    # sigmas bounded on both sides: the share within the range honest sigmas would give, and the
    # bands' RMS normalized error inside its 95 % interval (sigmas twice too large fall under it)
    lo, hi = s["within_2_sigma_honest_90"]
    assert lo <= s["within_2_sigma"] <= hi or s["within_2_sigma"] == pytest.approx(hi)
    lo, hi = s["band_z_rms_95"]
    assert lo < s["band_z_rms"] < hi, (s["band_z_rms"], lo, hi)


def test_the_seed_method_is_far_worse_on_the_same_frames(scene_dir):
    results = {}
    for em, rm in (("subpixel", "exact"), ("seed", "approx")):
        est = Estimator(EstimatorSettings(CAL, STOCK, edge_method=em, range_model=rm), ClassicalSegmenter())
        res = [{"source": str(f), "detections": est.process(cv2.imread(str(f)))[0]}
               for f in sorted(scene_dir.glob("frame_*.jpg"))]
        results[em] = score_scene(scene_dir / "truth.jsonl", res)["rmse_m"]
    assert results["seed"] > 5 * results["subpixel"]


@pytest.mark.parametrize("kind", ["lamps only", "head-on lights"])
def test_no_detections_without_a_side_in_view(kind):
    light = Lighting(headlights=True, exposure=0.6)
    if kind == "lamps only":
        scene = Scene(None, lighting=Lighting())
    else:
        from sim.scene import Track
        scene = Scene(GEOMETRY, Track(0.0, 80.0, 180.0), front_m=0.0, n_cars=1, lighting=light)
    frame = render_scene(RIG, scene, np.random.default_rng(1), ss=1)
    est = Estimator(EstimatorSettings(CAL, STOCK), ClassicalSegmenter())
    assert est.process(frame.image)[0] == []


def test_adjacent_cars_are_one_instance_each():
    seq = preset_sequence("parallel", RIG, GEOMETRY, 5, np.random.default_rng(2))
    scene, sensor = seq[2]
    frame = render_scene(RIG, scene, np.random.default_rng(2), ss=1, sensor=sensor)
    dets = Estimator(EstimatorSettings(CAL, STOCK), ClassicalSegmenter()).process(frame.image).detections
    assert len(dets) >= len([i for i in frame.instances if not i["clipped"]])
    ranges = sorted(d["range_m"] for d in dets)
    assert len(set(np.round(ranges))) == len(ranges)  # distinct cars, distinct ranges


def test_run_writes_one_line_per_frame_and_skips_bad_frames(scene_dir, train, tmp_path):
    bad = tmp_path / "broken.jpg"
    bad.write_bytes(b"not a jpeg")
    out = tmp_path / "results.jsonl"
    r = estimate("run", scene_dir, bad, "--train-config", train, "--out", out, "--annotate", tmp_path / "ann", "--json")
    assert r.exit_code == 0, r.stderr
    summary = json.loads(r.stdout)
    assert summary["frames"] == 3 and summary["skipped_frames"] == 1
    assert summary["detections"] == 3 and summary["unranged"] == 0
    lines = out.read_text().splitlines()
    assert len(lines) == 3
    assert [json.loads(x)["frame"] for x in lines] == [0, 1, 2]  # frames are numbered in input order
    frame = json.loads(lines[0])
    det = frame["detections"][0]
    assert set(det) >= {"id", "score", "polygon", "stock", "range_m", "range_sigma_m", "side_line", "samples"}
    assert set(det["samples"][0]) == {"u", "v_top", "v_bottom", "range_m", "range_sigma_m", "x_m", "z_m"}
    assert frame["unranged"] == [] and "NaN" not in out.read_text() and "Infinity" not in out.read_text()
    assert len(list((tmp_path / "ann").glob("*.jpg"))) == 3
    ev = estimate("eval", out, "--truth", scene_dir / "truth.jsonl", "--json")
    assert ev.exit_code == 0, ev.stderr
    m = json.loads(ev.stdout)
    assert m["recall"] == 1.0 and m["rmse_m"] < 0.15


def test_workers_give_the_same_results_as_one_process(scene_dir, train, tmp_path):
    outs = []
    for w in (1, 2):
        out = tmp_path / f"w{w}.jsonl"
        r = estimate("run", scene_dir, "--train-config", train, "--out", out, "--workers", w, "--json")
        assert r.exit_code == 0, r.stderr
        assert json.loads(r.stdout)["workers"] == w
        records = [json.loads(x) for x in out.read_text().splitlines()]
        assert all(0 < r.pop("process_ms") < 60e3 for r in records)  # each frame's own time, in its worker
        outs.append(records)
    assert outs[0] == outs[1]  # the same results, whatever the timing
    # ... and right, not only alike
    s = score_scene(scene_dir / "truth.jsonl", outs[1])
    assert s["recall"] == 1.0 and s["rmse_m"] < 0.15 and s["frames"] == 3
    empty = tmp_path / "empty"
    empty.mkdir()
    for w in (1, 2):  # an empty input is refused the same way, however many workers
        r = estimate("run", empty, "--train-config", train, "--out", tmp_path / "e.jsonl", "--workers", w)
        assert r.exit_code == 1 and "no images found" in r.stderr


def test_approx_model_is_the_papers_formula_and_the_exact_one_the_truth(scene_dir, train, tmp_path):
    fy = load_train(train).model.camera.fy
    scores = {}
    for model in ("exact", "approx"):
        out = tmp_path / f"{model}.jsonl"
        assert estimate("run", scene_dir, "--train-config", train, "--out", out, "--range-model", model).exit_code == 0
        results = [json.loads(x) for x in out.read_text().splitlines()]
        scores[model] = score_scene(scene_dir / "truth.jsonl", results)
        if model == "approx":  # D = H f / h on every sample, h the band's pixel height at its column
            s = [x for r in results for d in r["detections"] for x in d["samples"]]
            d_paper = [GEOMETRY.window_height_m * fy / (x["v_bottom"] - x["v_top"]) for x in s]
            np.testing.assert_allclose([x["range_m"] for x in s], d_paper, rtol=2e-4)
    assert scores["exact"]["rmse_m"] < 0.15 and abs(scores["exact"]["bias_m"]) < 0.05
    # the pitched camera's approximation is off by far more than the exact model (metres, not centimetres)
    assert scores["approx"]["rmse_m"] > 10 * scores["exact"]["rmse_m"] and scores["approx"]["rmse_m"] > 0.3


def test_a_train_without_its_camera_height_is_ranged_with_a_note_that_the_second_look_is_off(scene_dir, train, fleet,
                                                                                            tmp_path):
    assert "second look" not in estimate("run", scene_dir, "--train-config", train, "--out", tmp_path / "a.jsonl").stderr
    assert fleet("set", "TWL-EXAMPLE-A", "mounting.height_above_rail_m=null").exit_code == 0
    r = estimate("run", scene_dir, "--train-config", train, "--out", tmp_path / "b.jsonl", "--json")
    assert r.exit_code == 0, r.stderr
    assert "mounting.height_above_rail_m is not set" in r.stderr and json.loads(r.stdout)["detections"] == 3
    # and the window-height check is off: said once a run (not once a frame), and in the summary
    assert r.stderr.count("not checked against the stock's window heights") == 1
    assert json.loads(r.stdout)["height_check"] is False


def test_the_summary_counts_rejected_bands_by_check_and_the_records_list_them(scene_dir, train, fleet, tmp_path):
    ok = estimate("run", scene_dir, "--train-config", train, "--out", tmp_path / "a.jsonl", "--json")
    s = json.loads(ok.stdout)
    assert s["height_check"] is True and s["rejected"] == 0 and s["rejected_by_check"] == {}
    assert "window heights" not in ok.stderr
    # the camera said to sit 1.5 m higher than it does: every car's windows seem 1.5 m too high
    assert fleet("set", "TWL-EXAMPLE-A", "mounting.height_above_rail_m=5.0").exit_code == 0
    r = estimate("run", scene_dir, "--train-config", train, "--out", tmp_path / "b.jsonl", "--json")
    s = json.loads(r.stdout)
    assert s["detections"] == 0 and s["rejected"] == 3 and s["rejected_by_check"] == {"height": 3}
    recs = [json.loads(x) for x in (tmp_path / "b.jsonl").read_text().splitlines()]
    rej = [b for rec in recs for b in rec["rejected"]]
    assert len(rej) == 3 and all(b["check"] == "height" and "1.50 m above the stock's" in b["reason"] for b in rej)
    assert all(len(b["polygon"]) >= 4 and b["range_m"] > 0 for b in rej)


def test_with_the_line_a_band_beside_no_track_is_rejected(scene_dir, train, fleet_dir, tmp_path):
    # the single-car preset: the car on the track 4 m right of the camera's, as T2 of the example line lies of T1
    line = fleet_dir / "lines" / "turnout-example.yaml"
    ok = estimate("run", scene_dir, "--train-config", train, "--out", tmp_path / "a.jsonl", "--line", line, "--at", "T1:0",
                  "--json")
    s = json.loads(ok.stdout)
    assert ok.exit_code == 0 and s["detections"] == 3 and s["rejected"] == 0
    assert s["line"]["line_id"] == "turnout-example" and len(s["line"]["sha256"]) == 64 and s["line"]["track"] == "T1"
    # said to stand on T2 instead: no track lies 4 m to its right (T1 lies 4 m to its left)
    r = estimate("run", scene_dir, "--train-config", train, "--out", tmp_path / "b.jsonl", "--line", line, "--at", "T2:0",
                 "--json")
    s = json.loads(r.stdout)
    assert s["detections"] == 0 and s["rejected_by_check"] == {"lateral": 3}
    # facing down T2 at chainage 0, T1 lies to the right, 4 m: the car passes again
    r = estimate("run", scene_dir, "--train-config", train, "--out", tmp_path / "c.jsonl", "--line", line, "--at",
                 "T2:0:down", "--json")
    assert json.loads(r.stdout)["detections"] == 3


def test_with_the_line_and_a_frame_rate_each_record_holds_the_carriages_tracks(tmp_path, train, fleet_dir):
    # the single-car preset's car moves away from the camera, 6 m a frame: at 4 frames/s, 24 m/s
    scene = tmp_path / "scene"
    write_scene(scene, RIG, GEOMETRY, "single-car", 6, np.random.default_rng(3), fmt="jpg")
    line = fleet_dir / "lines" / "turnout-example.yaml"
    out = tmp_path / "r.jsonl"
    r = estimate("run", scene, "--train-config", train, "--out", out, "--line", line, "--at", "T1:0", "--fps", 4,
                 "--json")
    s = json.loads(r.stdout)
    assert r.exit_code == 0 and s["confirmed_tracks"] == 1 and s["untimed_frames"] == 0
    recs = [json.loads(x) for x in out.read_text().splitlines()]
    truth = [json.loads(x) for x in (scene / "truth.jsonl").read_text().splitlines()]
    assert [rec["time_s"] for rec in recs] == pytest.approx([k / 4 for k in range(6)])
    assert all(len(rec["tracks"]) == 1 and rec["tracks"][0]["id"] == 0 and rec["tracks"][0]["line_track"] == "T2"
               for rec in recs)
    assert [rec["tracks"][0]["confirmed"] for rec in recs] == [False, False, True, True, True, True]
    assert recs[-1]["tracks"][0]["detection"] == recs[-1]["detections"][0]["id"]
    # once confirmed the car is a train of one, its id on the car's track and in the record's trains
    assert [rec["trains"] for rec in recs[:2]] == [[], []] and [rec["tracks"][0]["train"] for rec in recs[:2]] == [None] * 2
    assert all(rec["trains"] == [{"id": 0, "line_track": "T2", "cars": [0], "centres_m": [rec["tracks"][0]["chainage_m"]],
                                  "speed_mps": rec["tracks"][0]["speed_mps"]}] and rec["tracks"][0]["train"] == 0
               for rec in recs[2:])
    # the car's speed along T2 from the truth's front positions (the along-track coordinate grows away from us)
    fronts = [t["scene"]["front_m"] for t in truth]
    v_true = (fronts[-1] - fronts[0]) / (5 / 4)
    assert recs[-1]["tracks"][0]["speed_mps"] == pytest.approx(v_true, abs=1.5)
    # without a frame rate, images have no time: no tracks, and a note says so
    r = estimate("run", scene, "--train-config", train, "--out", out, "--line", line, "--at", "T1:0", "--json")
    assert "--fps" in r.stderr and json.loads(r.stdout)["untimed_frames"] == 6
    assert all("tracks" not in json.loads(x) for x in out.read_text().splitlines())


@pytest.mark.parametrize("args, code, message", [
    (["--line", "LINE"], 2, "--line and --at"),
    (["--at", "T1:0"], 2, "--line and --at"),
    (["--line", "LINE", "--at", "T1"], 2, "TRACK:CHAINAGE_M"),
    (["--line", "LINE", "--at", "T7:0"], 1, "no track 'T7'"),
    (["--line", "LINE", "--at", "T1:900"], 1, "lies off track 'T1'"),
])
def test_line_options_that_do_not_fit_are_usage_or_input_errors(scene_dir, train, fleet_dir, tmp_path, args, code, message):
    line = str(fleet_dir / "lines" / "turnout-example.yaml")
    out = tmp_path / "r.jsonl"
    r = estimate("run", scene_dir, "--train-config", train, "--out", out, *[line if a == "LINE" else a for a in args])
    assert r.exit_code == code and message in r.stderr, r.stderr
    if code == 1:
        assert r.stderr.startswith(f"error: {line}:") and len(r.stderr.strip().splitlines()) == 1
    assert not out.exists()


def test_uncalibrated_train_is_refused(scene_dir, fleet_dir, tmp_path):
    out = tmp_path / "r.jsonl"
    r = estimate("run", scene_dir, "--train-config", fleet_dir / "trains" / "TWL-EXAMPLE-B.yaml", "--out", out)
    assert r.exit_code == 1 and "camera" in r.stderr and len(r.stderr.strip().splitlines()) == 1
    assert not out.exists()


def test_pitch_measured_with_other_intrinsics_is_refused(scene_dir, fleet, fleet_dir, tmp_path):
    assert fleet("set", "TWL-EXAMPLE-A", "camera.fx=2960.0").exit_code == 0
    r = estimate("run", scene_dir, "--train-config", fleet_dir / "trains" / "TWL-EXAMPLE-A.yaml", "--out",
                 tmp_path / "r.jsonl", "--json")
    assert r.exit_code == 1 and "intrinsics_id" in r.stderr
    assert json.loads(r.stdout)["ok"] is False


def test_out_is_required_and_bad_choices_are_usage_or_input_errors(scene_dir, train, tmp_path):
    assert estimate("run", scene_dir, "--train-config", train).exit_code == 2
    r = estimate("run", scene_dir, "--train-config", train, "--out", tmp_path / "r.jsonl", "--range-model", "magic")
    assert r.exit_code == 1 and "--range-model" in r.stderr


def test_eval_refuses_a_file_that_is_not_results(scene_dir, tmp_path):
    junk = tmp_path / "junk.jsonl"
    junk.write_text('{"a": 1}\n')
    r = estimate("eval", junk, "--truth", scene_dir / "truth.jsonl")
    assert r.exit_code == 1 and "junk.jsonl:1" in r.stderr


def test_rounded_corners_are_corrected_at_far_range(tmp_path):
    """At 45-100 m the windows are a pixel or two wide: uncorrected, corners make every range long."""
    rig = default_rig(5.0)
    write_scene(tmp_path, rig, GEOMETRY, "single-car", 4, np.random.default_rng(5), fmt="jpg")
    cal = Calibration(rig.camera, rig.pitch_rad, rig.roll_rad)
    bias = {}
    for name, stock in (("corrected", STOCK[0]), ("sharp", StockCandidate("sharp", 0.793, 9))):
        est = Estimator(EstimatorSettings(cal, (stock,)), ClassicalSegmenter())
        res = [{"source": str(f), "detections": est.process(cv2.imread(str(f)))[0]}
               for f in sorted(tmp_path.glob("frame_*.jpg"))]
        bias[name] = score_scene(tmp_path / "truth.jsonl", res)["bias_m"]
    assert abs(bias["corrected"]) < 0.15
    assert bias["sharp"] > bias["corrected"] + 0.15


def test_eval_scores_a_yolo_labelled_folder_like_the_truth_masks(train, tmp_path):
    """Real footage comes labelled in YOLO format: its segmentation scores match the renderer's masks."""
    data = tmp_path / "yolo"
    write_scene(data, RIG, GEOMETRY, "parallel", 5, np.random.default_rng(4), fmt="yolo")
    out = tmp_path / "r.jsonl"
    assert estimate("run", data / "images" / "*" / "*.jpg", "--train-config", train, "--out", out).exit_code == 0
    by_labels = json.loads(estimate("eval", out, "--labels", data, "--json").stdout)
    by_truth = json.loads(estimate("eval", out, "--truth", data / "truth.jsonl", "--json").stdout)
    assert by_labels["frames"] == 5 and by_labels["labelled_bands"] >= 5
    assert by_labels["recall_ranged"] >= 0.8 and by_labels["recall_seen"] >= 0.8
    assert by_labels["false_positives"] == 0
    assert by_labels["miou"] == pytest.approx(by_truth["miou"], abs=0.03)
    assert "rmse_m" not in by_labels and "coverage" not in by_labels
    assert estimate("eval", out).exit_code == 2


class _ShiftedSegmenter:
    """The classical segmenter's instances, their masks moved down by a few pixels (a coarse segmenter)."""

    name = "shifted"

    def __init__(self, shift_px, tolerance_px):
        self.inner, self.shift, self.edge_tolerance_px = ClassicalSegmenter(), shift_px, tolerance_px

    def segment(self, image):
        from estimator.segment import Instance

        out = []
        for i in self.inner.segment(image):
            u0, v0, u1, v1 = i.box
            out.append(Instance((u0, v0 + self.shift, u1, v1 + self.shift), i.mask, i.polygon_px + [0, self.shift], i.score))
        return out


def test_coarse_masks_are_followed_to_the_edges_within_their_tolerance(scene_dir):
    scores = {}
    for tol in (0, 8):
        est = Estimator(EstimatorSettings(CAL, STOCK), _ShiftedSegmenter(6, tol))
        res = [{"source": str(f), "detections": est.process(cv2.imread(str(f)))[0]} for f in sorted(scene_dir.glob("frame_*.jpg"))]
        scores[tol] = score_scene(scene_dir / "truth.jsonl", res)
    assert scores[8]["rmse_m"] < 0.15 and abs(scores[8]["bias_m"]) < 0.05
    assert scores[0].get("rmse_m", np.inf) > 2 * scores[8]["rmse_m"] or scores[0]["coverage"] < 0.5


class _GrownSegmenter:
    """The classical segmenter's instances, their masks grown by a few pixels (a coarse segmenter)."""

    name = "grown"

    def __init__(self, grow_px, tolerance_px):
        self.inner, self.grow, self.edge_tolerance_px = ClassicalSegmenter(), grow_px, tolerance_px

    def segment(self, image):
        from estimator.segment import instance_from_mask

        H, W = image.shape[:2]
        k = np.ones((2 * self.grow + 1,) * 2, np.uint8)
        out = []
        for i in self.inner.segment(image):
            full = np.zeros((H, W), np.uint8)
            u0, v0, u1, v1 = i.box
            full[v0:v1, u0:u1] = i.mask
            out.append(instance_from_mask(cv2.dilate(full, k) > 0, (0, 0), i.score))
        return out


def test_a_coarse_mask_reaching_the_image_border_takes_no_edge_there(tmp_path):
    """A near car cut by the frame's top: its upper edge is out of view, not the first rise inside the band."""
    from sim.dataset import frame_truth

    scene, sensor = preset_sequence("glare", RIG, GEOMETRY, 40, np.random.default_rng(7))[14]
    frame = render_scene(RIG, scene, np.random.default_rng(3), ss=2, sensor=sensor)
    cv2.imwrite(str(tmp_path / "mask.png"), frame.mask)
    truth = frame_truth(RIG, scene, "glare", 0, "frame.png", frame.instances, "mask.png", 0.0)
    (tmp_path / "truth.jsonl").write_text(json.dumps(truth) + "\n")
    assert any(min(p[1] for poly in t["polygons"] for p in poly) <= 0.5 for t in frame.instances)  # cut by the top
    est = Estimator(EstimatorSettings(CAL, STOCK), _GrownSegmenter(4, 8))
    dets = est.process(frame.image).detections
    r = score_scene(tmp_path / "truth.jsonl", [{"source": "frame.png", "detections": dets}])
    assert r["recall"] == 1.0 and r["rmse_m"] < 1.0  # without the rule: about 30 m


class _CroppedSegmenter:
    """The classical segmenter's instances, each changed by ``crop`` (None: dropped)."""

    name = "cropped"

    def __init__(self, crop):
        self.crop = crop

    def segment(self, image):
        return [c for c in map(self.crop, ClassicalSegmenter().segment(image)) if c is not None]


class _MergingSegmenter:
    """The classical segmenter's instances merged into one (a segmenter that sees a train's cars as one band)."""

    name = "merging"

    def segment(self, image):
        from estimator.segment import merge_instances

        found = ClassicalSegmenter().segment(image)
        merged = found[0] if found else None
        for i in found[1:]:
            merged = merge_instances(merged, i, image.shape[:2])
        return [merged] if merged is not None else []


def test_a_band_holding_several_cars_is_cut_between_them():
    seq = preset_sequence("parallel", RIG, GEOMETRY, 5, np.random.default_rng(2))
    scene, sensor = seq[2]
    frame = render_scene(RIG, scene, np.random.default_rng(2), ss=1, sensor=sensor)
    apart = Estimator(EstimatorSettings(CAL, STOCK), ClassicalSegmenter()).process(frame.image).detections
    assert len(ClassicalSegmenter().segment(frame.image)) >= 2
    merged = Estimator(EstimatorSettings(CAL, STOCK), _MergingSegmenter()).process(frame.image).detections
    assert len(merged) == len(apart)
    for a, b in zip(sorted(d["range_m"] for d in apart), sorted(d["range_m"] for d in merged)):
        assert b == pytest.approx(a, abs=0.05)


def test_a_car_cut_by_the_frame_top_is_reported_unranged_and_scored_as_segmentation(tmp_path):
    """Glare preset, first frame: the second car's upper edge is above the frame all along."""
    seq = preset_sequence("glare", RIG, GEOMETRY, 40, np.random.default_rng(7))
    scene, sensor = seq[0]
    frame = render_scene(RIG, scene, np.random.default_rng(7), ss=1, sensor=sensor)
    cut = [i for i in frame.instances if i["pixels"] > 100 and not any(c["edges_visible"] for c in i["columns"])]
    assert cut, "the scene no longer has a car cut by the frame's top"
    result = Estimator(EstimatorSettings(CAL, STOCK), ClassicalSegmenter()).process(frame.image)
    assert len(result.detections) >= 1 and len(result.unranged) == len(cut)
    band = result.unranged[0]
    assert band["reason"] == "top edge out of view" and "range_m" not in band
    assert band["id"] == len(result.detections)
    truth = frame.mask == cut[0]["mask_id"]
    got = rasterize(np.asarray(band["polygon"]), truth.shape)
    assert np.sum(truth & got) / np.sum(truth | got) > 0.7
    # estimate eval counts its pixels as segmented, without counting it found or ranged
    from estimator.evaluate import SceneScore
    truth_frame = {"file": "f.jpg", "instances": frame.instances, "mask_array": frame.mask,
                   "camera": None}
    with_cut, without = SceneScore("a"), SceneScore("b")
    with_cut.add_frame(truth_frame, result.record(source="f.jpg"), tmp_path)
    without.add_frame(truth_frame, result._replace(unranged=[]).record(source="f.jpg"), tmp_path)
    a, b = with_cut.summary(), without.summary()
    assert a["mpa"] > b["mpa"] + 0.01 and a["false_positives"] == 0
    assert a["recall"] == b["recall"] and a["samples"] == b["samples"]
    # alone (the segmenter sees the cut car only), it could be a lit body's edge or a lamp: not reported
    u_cut = int(min(p[0] for p in cut[0]["polygon"])) - 1
    alone = _CroppedSegmenter(lambda inst: split_instance(inst, u_cut, frame.image.shape[:2])[1])
    result = Estimator(EstimatorSettings(CAL, STOCK), alone).process(frame.image)
    assert result.detections == [] and result.unranged == []



def test_live_frames_are_ranged_at_once_and_like_files(scene_dir, tmp_path):
    from estimator.runner import run_frames
    from estimator.sources import Frame

    est = Estimator(EstimatorSettings(CAL, STOCK), ClassicalSegmenter())
    images = [cv2.imread(str(f)) for f in sorted(scene_dir.glob("frame_*.jpg"))]
    lines = {}
    for live in (False, True):
        frames = [Frame(i, f"cam#{i}", float(i), im, live=live) for i, im in enumerate(images)]
        summary = run_frames(est, iter(frames), tmp_path / f"{live}.jsonl")
        assert summary["live"] is live and summary["frames"] == len(images)
        lines[live] = [json.loads(x)["detections"] for x in (tmp_path / f"{live}.jsonl").read_text().splitlines()]
    assert lines[True] == lines[False] == [est.process(im).detections for im in images]


def test_a_camera_rolled_from_its_calibration_is_warned_of_every_25_frames_of_the_run():
    rolled = default_rig(8.0, roll_deg=4.0)
    scene, sensor = preset_sequence("single-car", rolled, GEOMETRY, 3, np.random.default_rng(5))[1]
    image = render_scene(rolled, scene, np.random.default_rng(5), ss=2, sensor=sensor).image
    est = Estimator(EstimatorSettings(CAL, STOCK), ClassicalSegmenter())  # calibrated level: the image leans 4 deg
    instances = est.segment(image)
    # by the frames' index in the run, whatever this estimator ranged before (frames 3..8 of another worker)
    results = {k: est.range(image, instances, frame=k) for k in (*range(3, 9), 24, 25, 26, 50, 0)}
    warned = sorted(k for k, r in results.items() if any("check pitch and roll" in w for w in r.warnings))
    assert warned == [0, 25, 50] == sorted(k for k, r in results.items() if r.lean_check is not None)
    assert all(sum("check pitch and roll" in w for w in results[k].warnings) == 1 for k in warned)  # one band
    lean = results[0].lean_check
    assert abs(lean["seen_deg"] - lean["expected_deg"]) > 2.0 and results[25].lean_check == lean
    assert est.process(image).lean_check == lean  # a frame outside a run is checked
    right = Estimator(EstimatorSettings(Calibration(rolled.camera, rolled.pitch_rad, rolled.roll_rad), STOCK),
                      ClassicalSegmenter())
    checked = right.process(image)
    assert not any("check pitch and roll" in w for w in checked.warnings)
    assert abs(checked.lean_check["seen_deg"] - checked.lean_check["expected_deg"]) < 1.0


class _LitterSegmenter:
    """The classical segmenter's instances and ``n`` small junk ones of score ``score`` (lamps, signs) in the sky."""

    name = "littered"

    def __init__(self, n, score):
        self.inner, self.n, self.score = ClassicalSegmenter(), n, score

    def segment(self, image):
        from estimator.segment import Instance

        junk = []
        for k in range(self.n):
            u0, v0 = 20 + 30 * k, 10
            poly = np.array([[u0, v0], [u0 + 11, v0], [u0 + 11, v0 + 5], [u0, v0 + 5]], np.float64)
            junk.append(Instance((u0, v0, u0 + 12, v0 + 6), np.ones((6, 12), bool), poly, self.score))
        return self.inner.segment(image) + junk


def test_a_checked_frame_tries_the_verticals_on_three_bands_at_most(scene_dir, monkeypatch):
    """A frame of many bands on none of which the verticals can be seen: the check is tried on the first 3 (in the
    frame's order) and then given up, in a checked frame (index 0, 25, ...) only."""
    import estimator.pipeline as pipeline

    calls = []
    monkeypatch.setattr(pipeline, "vertical_angle_from_image", lambda *a, **k: calls.append(1) or (None, 0))
    frame = cv2.imread(str(sorted(scene_dir.glob("frame_*.jpg"))[0]))
    est = Estimator(EstimatorSettings(CAL, STOCK), _LitterSegmenter(8, 0.5))
    instances = est.segment(frame)
    assert len(instances) >= 8
    for k, want in ((0, 3), (1, 0), (24, 0), (25, 3)):
        calls.clear()
        result = est.range(frame, instances, frame=k)
        assert len(calls) == want and result.lean_check is None, k


def test_a_frame_examines_at_most_its_cap_of_candidates_best_scored_first(scene_dir):
    """12 candidates a frame by default: with 20 junk instances scored below the car's, the car is still
    ranged and the frame records that the cap bit; with 12 junk scored above it, the car is not examined."""
    frame = cv2.imread(str(sorted(scene_dir.glob("frame_*.jpg"))[0]))
    plain = Estimator(EstimatorSettings(CAL, STOCK), ClassicalSegmenter()).process(frame)
    n_real = len(ClassicalSegmenter().segment(frame))
    assert len(plain.detections) == 1 and plain.capped is None and "capped" not in plain.record()
    low = Estimator(EstimatorSettings(CAL, STOCK), _LitterSegmenter(20, 0.01)).process(frame)
    assert [d["range_m"] for d in low.detections] == [d["range_m"] for d in plain.detections]
    assert low.capped == {"candidates": n_real + 20, "examined": 12} and low.record()["capped"] == low.capped
    assert f"{n_real + 20} candidate bands: the 12 best scored examined, the rest not" in low.warnings
    high = Estimator(EstimatorSettings(CAL, STOCK), _LitterSegmenter(12, 1.0)).process(frame)
    assert high.detections == [] and high.capped == {"candidates": n_real + 12, "examined": 12}
    roomy = Estimator(EstimatorSettings(CAL, STOCK, max_candidates=40), _LitterSegmenter(20, 0.01)).process(frame)
    assert roomy.capped is None and len(roomy.detections) == 1
    with pytest.raises(ValueError, match="^max_candidates: must be at least 1, got 0$"):
        EstimatorSettings(CAL, STOCK, max_candidates=0)


def test_a_live_frames_budget_stops_examining_candidates_best_scored_first_and_is_recorded(scene_dir):
    import time

    frame = cv2.imread(str(sorted(scene_dir.glob("frame_*.jpg"))[0]))
    est = Estimator(EstimatorSettings(CAL, STOCK), _LitterSegmenter(3, 0.01))
    order = []
    examine = est._instance

    def slow(image, inst, splits, edges=None):  # each candidate takes 60 ms
        order.append(inst.score)
        time.sleep(0.06)
        return examine(image, inst, splits, edges)

    est._instance = slow
    instances = est.segment(frame)
    res = est.range(frame, instances, deadline=time.perf_counter() + 0.03)
    assert order == [max(i.score for i in instances)]  # the best scored only: the deadline passed during it
    assert res.budget == {"candidates": len(instances), "examined": 1} and res.record()["budget"] == res.budget
    assert len(res.detections) == 1 and "frame time budget spent: 1 of" in res.warnings[0]
    order.clear()
    full = est.range(frame, instances)  # no deadline (files): all, widest first
    assert len(order) == len(instances) and full.budget is None and "budget" not in full.record()


class _FakeCamera:
    """A live source delivering one frame every ``period_s`` (its image numbered in its first pixel)."""

    def __init__(self, image, period_s, n):
        self.image, self.period_s, self.n, self.i = image, period_s, n, 0

    def read(self):
        import time

        time.sleep(self.period_s)
        self.i += 1
        if self.i > self.n:
            return False, None
        return True, self.image.copy()

    def release(self):
        pass


def test_a_live_source_yields_its_newest_frame_and_drops_the_stale_ones():
    import time

    from estimator.sources import _live

    cam = _FakeCamera(np.zeros((4, 4, 3), np.uint8), 0.01, 400)
    frames = _live("cam", 0, 6, capture=cam)
    got = []
    for fr in frames:
        got.append((fr.source, fr.dropped, cam.i))
        time.sleep(0.1)  # ranging takes 10 of the source's frame periods
    seqs = [int(s.split("#")[1]) for s, _, _ in got]
    assert len(got) == 6 and all(fr_ok.startswith("cam#") for fr_ok, _, _ in got)
    # each frame is about the newest when taken (a few more may come while it is handed over), the rest dropped
    assert all(i - (q + 1) <= 3 for q, (_, _, i) in zip(seqs, got))
    assert all(d == b - a - 1 for (a, b), d in zip(zip(seqs, seqs[1:]), [d for _, d, _ in got[1:]]))
    assert sum(d for _, d, _ in got[1:]) >= 5 * 4  # about 9 stale frames dropped before each


def test_a_live_source_that_ends_or_fails_ends_the_run_and_its_capture_is_released():
    from estimator.sources import _live

    cam = _FakeCamera(np.zeros((4, 4, 3), np.uint8), 0.02, 3)  # three frames, then no more
    released = []
    cam.release = lambda: released.append(True)
    frames = list(_live("cam", 0, None, capture=cam))
    assert 1 <= len([f for f in frames if f.image is not None]) <= 3 and released == [True]

    class Broken(_FakeCamera):
        def read(self):
            raise OSError("stream lost")

    broken = Broken(None, 0.0, 0)
    got = list(_live("cam", 0, None, capture=broken))  # the reader's failure ends the run, said once, no hang
    assert [f.problem for f in got] == ["the source failed: OSError: stream lost"]


def test_live_records_say_what_was_dropped_and_budgeted_and_files_never_are(scene_dir, tmp_path):
    from estimator.runner import run_frames
    from estimator.sources import _live, iter_frames

    image = cv2.imread(str(sorted(scene_dir.glob("frame_*.jpg"))[0]))
    est = Estimator(EstimatorSettings(CAL, STOCK), _LitterSegmenter(3, 0.01))
    s = run_frames(est, _live("cam", 0, 4, capture=_FakeCamera(image, 0.01, 100)), tmp_path / "live.jsonl",
                   frame_budget_ms=0.001)
    recs = [json.loads(x) for x in (tmp_path / "live.jsonl").read_text().splitlines()]
    # the budget is spent by the segmentation: each frame still ranges its best scored candidate (the car)
    assert s["live"] and s["frames_over_budget"] == 4 and all(r["budget"]["examined"] == 1 for r in recs)
    # each record numbered as written, and a live frame's age from its capture to its record
    assert [r["seq"] for r in recs] == list(range(4)) and all(0 < r["age_s"] < 5 for r in recs)
    assert all(len(r["detections"]) == 1 for r in recs)
    assert s["dropped_stale_frames"] == sum(r.get("dropped_before", 0) for r in recs) > 0
    files = run_frames(est, iter_frames([str(scene_dir)], 3), tmp_path / "files.jsonl", frame_budget_ms=0.001)
    recs = [json.loads(x) for x in (tmp_path / "files.jsonl").read_text().splitlines()]
    assert files["frames_over_budget"] == 0 and files["dropped_stale_frames"] == 0
    assert all("budget" not in r and "dropped_before" not in r and "age_s" not in r and r["detections"] for r in recs)


def test_with_several_stocks_a_band_is_rejected_only_when_it_fits_none_of_them(scene_dir):
    frame = cv2.imread(str(sorted(scene_dir.glob("frame_*.jpg"))[0]))
    right = StockCandidate.of("right", GEOMETRY)  # the rendered stock: windows 1.85 m above the rail
    other = StockCandidate("other", 0.95, 8, window_width_m=1.4, window_pitch_m=2.4, window_bottom_above_rail_m=0.9)
    wrong = StockCandidate("wrong", 0.793, 9, window_width_m=1.2, window_pitch_m=2.1, window_bottom_above_rail_m=0.9)
    h = RIG.height_above_rail_m
    for stocks in ((right, other), (other, right)):
        res = Estimator(EstimatorSettings(CAL, stocks, camera_height_above_rail_m=h), ClassicalSegmenter()).process(frame)
        assert len(res.detections) == 1 and res.rejected == []
    res = Estimator(EstimatorSettings(CAL, (wrong, other), camera_height_above_rail_m=h), ClassicalSegmenter()).process(frame)
    assert res.detections == [] and [b["check"] for b in res.rejected] == ["height"]


def test_with_the_line_each_record_decides_its_zones_and_the_summary_counts_them(tmp_path, train, fleet_dir):
    # the single-car preset's car on T2, moving away 6 m a frame (4 frames/s); a zone on T2 around its path
    scene = tmp_path / "scene"
    write_scene(scene, RIG, GEOMETRY, "single-car", 6, np.random.default_rng(3), fmt="jpg")
    doc = yaml.safe_load((fleet_dir / "lines" / "turnout-example.yaml").read_text())
    doc["zones"].append({"zone_id": "T2-test", "track": "T2", "from_chainage_m": 10.0, "to_chainage_m": 90.0})
    line = tmp_path / "lines" / "turnout-example.yaml"
    line.parent.mkdir()
    line.write_text(yaml.safe_dump(doc))
    out = tmp_path / "r.jsonl"
    r = estimate("run", scene, "--train-config", train, "--out", out, "--line", line, "--at", "T1:0", "--fps", 4,
                 "--json")
    assert r.exit_code == 0, r.stderr
    recs = [json.loads(x) for x in out.read_text().splitlines()]
    assert all(10.0 < rec["tracks"][0]["chainage_m"] < 90.0 for rec in recs)
    zones = [{z["zone"]: z for z in rec["zones"]} for rec in recs]
    # unknown while its track is tentative, occupied from the frame it is confirmed, with the track as evidence
    assert [z["T2-test"]["state"] for z in zones] == ["unknown", "unknown", "occupied", "occupied", "occupied", "occupied"]
    assert "unconfirmed track (0) may be in it" in zones[0]["T2-test"]["reason"]
    assert zones[2]["T2-test"]["track"] == 0 and zones[2]["T2-test"]["distance_m"] == 0.0
    # the example's zones: never clear from here (the crossover leaves our own track ahead: end on; T2 at W2 lies
    # beyond the view of the camera pitched 8 deg down)
    assert all(z[k]["state"] == "unknown" for z in zones for k in ("crossover", "T2-at-W2"))
    assert "out of the camera's view" in zones[0]["T2-at-W2"]["reason"]
    assert all(rec["conditions"]["light"] == "dark" and rec["conditions"]["glare"] is False for rec in recs)
    s = json.loads(r.stdout)
    # each record names the line it was decided on, by id and content hash, and its place in the run
    assert all(rec["line"] == {"line_id": "turnout-example", "sha256": s["line"]["sha256"]} for rec in recs)
    assert [rec["seq"] for rec in recs] == list(range(6))
    assert s["zone_frames"] == {"crossover": {"occupied": 0, "clear": 0, "unknown": 6},
                                "T2-at-W2": {"occupied": 0, "clear": 0, "unknown": 6},
                                "T2-test": {"occupied": 4, "clear": 0, "unknown": 2}}
    # the run's decision sequence (estimate zones): each zone's changes, and how long each state held
    seq = json.loads(estimate("zones", out, "--json").stdout)["zones"]
    assert [(c["frame"], c["state"], c["frames"], c["track"]) for c in seq["T2-test"]] == \
        [(0, "unknown", 2, 0), (2, "occupied", 4, 0)]
    assert [(c["state"], c["frames"]) for c in seq["crossover"]] == [("unknown", 6)]
    text = estimate("zones", out).stdout
    assert "zone T2-test:\n  frame 0 (0.00 s): unknown for 2 frame(s) track 0" in text
    assert "frame 2 (0.50 s): occupied for 4 frame(s) track 0" in text
    # its pictures: the tracks over time and the decisions' timeline
    r = estimate("zones", out, "--pictures", tmp_path / "pictures", "--json")
    assert json.loads(r.stdout)["pictures"] == [str(tmp_path / "pictures" / n) for n in ("tracks.png", "zones.png")]
    # each track's range: the distance to its side at the car's centre, as the band's ranged ends place it (the
    # midpoint of its first and last samples, in the level frame) once the band is seen whole
    whole = [rec for rec in recs if "length_m" in rec["detections"][0].get("windows", {})
             and not rec["detections"][0]["out_of_view"]]
    assert len(whole) >= 2
    for rec in whole:
        t, s0, s1 = rec["tracks"][0], rec["detections"][0]["samples"][0], rec["detections"][0]["samples"][-1]
        mid = np.hypot((s0["x_m"] + s1["x_m"]) / 2, (s0["z_m"] + s1["z_m"]) / 2)
        assert t["range_m"] == pytest.approx(mid, rel=0.03)
    # the first frame's band runs out of the image's right: the car's centre is half a band from its left end,
    # where the car's steady run seen whole in frames 2 and 3 puts it (not the visible part's midpoint, 3 m off)
    assert recs[0]["detections"][0]["out_of_view"] == ["right"]
    c2, c3 = (recs[i]["tracks"][0]["chainage_m"] for i in (2, 3))
    assert recs[0]["tracks"][0]["chainage_m"] == pytest.approx(c2 - 2 * (c3 - c2), abs=0.6)
    # its sigma: about a metre while the band is cut at one end, a few percent once the filter has settled
    assert 0.5 < recs[0]["tracks"][0]["range_sigma_m"] < 2.0 and 0 < recs[-1]["tracks"][0]["range_sigma_m"] < 0.03 * 60
    # without a frame rate: no tracks, and every zone unknown for that reason
    r = estimate("run", scene, "--train-config", train, "--out", out, "--line", line, "--at", "T1:0", "--json")
    recs = [json.loads(x) for x in out.read_text().splitlines()]
    assert all(z["state"] == "unknown" and "no time" in z["reason"] for rec in recs for z in rec["zones"])


def test_a_live_run_says_each_zone_decision_change_on_stderr(tmp_path, train, fleet_dir, capsys):
    from estimator.runner import run_frames
    from estimator.sources import Frame
    from estimator.train_setup import settings_from_train_config, zone_decider_of

    scene = tmp_path / "scene"
    write_scene(scene, RIG, GEOMETRY, "single-car", 6, np.random.default_rng(3), fmt="jpg")
    doc = yaml.safe_load((fleet_dir / "lines" / "turnout-example.yaml").read_text())
    doc["zones"] = [{"zone_id": "T2-test", "track": "T2", "from_chainage_m": 10.0, "to_chainage_m": 90.0}]
    line = tmp_path / "lines" / "turnout-example.yaml"
    line.parent.mkdir()
    line.write_text(yaml.safe_dump(doc))
    settings, _, _ = settings_from_train_config(train, None, line, "T1:0")
    est = Estimator(settings, ClassicalSegmenter())
    images = [cv2.imread(str(f)) for f in sorted(scene.glob("frame_*.jpg"))]
    for live in (True, False):
        frames = [Frame(i, f"cam#{i}", i / 4, im, live=live) for i, im in enumerate(images)]
        capsys.readouterr()
        run_frames(est, iter(frames), tmp_path / "r.jsonl", zones=zone_decider_of(line, settings, ("dark",)))
        said = [ln for ln in capsys.readouterr().err.splitlines() if ln.startswith("zone ")]
        if live:  # each change once, as it happens: unknown while the track is tentative, then occupied
            assert len(said) == 2 and said[0].startswith("zone T2-test: start -> unknown at 0.00 s track 0")
            assert said[1].startswith("zone T2-test: unknown -> occupied at 0.50 s track 0, 0.0 m off")
        else:  # file runs keep stderr for their progress
            assert said == []


def test_a_silent_live_source_gets_heartbeat_records_whose_zones_are_unknown(tmp_path, train, fleet_dir, scene_dir):
    from estimator.runner import run_frames
    from estimator.sources import _live
    from estimator.train_setup import settings_from_train_config, zone_decider_of

    line = fleet_dir / "lines" / "turnout-example.yaml"
    settings, _, record = settings_from_train_config(train, None, line, "T1:0")
    est = Estimator(settings, ClassicalSegmenter())
    image = cv2.imread(str(sorted(scene_dir.glob("frame_*.jpg"))[0]))
    # a camera that delivers a frame every 0.35 s, against a heartbeat of 0.1 s: three heartbeats before each frame
    frames = _live("cam", 0, 2, capture=_FakeCamera(image, 0.35, 2), heartbeat_s=0.1)
    s = run_frames(est, frames, tmp_path / "live.jsonl", zones=zone_decider_of(line, settings, ("dark",)), line=record,
                   heartbeat_s=0.1)
    recs = [json.loads(x) for x in (tmp_path / "live.jsonl").read_text().splitlines()]
    beats = [r for r in recs if r.get("heartbeat")]
    assert s["frames"] == 2 and s["heartbeats"] == len(beats) >= 4
    assert [r["seq"] for r in recs] == list(range(len(recs)))  # heartbeats are numbered with the frames
    assert all(r["detections"] == [] and r["warnings"] == ["no frame from the source for 0.1 s"] for r in beats)
    assert all(z["state"] == "unknown" and z["reason"] == "no frame from the source for 0.1 s"
               for r in beats for z in r["zones"])
    assert all(r["line"]["line_id"] == "turnout-example" for r in recs)
    # without a heartbeat interval a source's silence writes nothing
    quiet = run_frames(est, _live("cam", 0, 2, capture=_FakeCamera(image, 0.35, 2)), tmp_path / "quiet.jsonl",
                       zones=zone_decider_of(line, settings, ("dark",)))
    assert quiet["heartbeats"] == 0 and quiet["frames"] == 2


def test_a_moving_camera_train_is_placed_by_its_odometry_each_frame_and_a_gap_leaves_its_zones_unknown(
        tmp_path, train, fleet_dir):
    from calib.config.files import load_line
    from sim.dataset import write_sequence
    from sim.sequences import line_sequence

    line_path = fleet_dir / "lines" / "turnout-example.yaml"
    seq = line_sequence(load_line(line_path).model, "T1", 0.0, RIG, GEOMETRY, "moving", 50, 10.0,
                        np.random.default_rng(5))
    d = tmp_path / "moving"
    write_sequence(d, RIG, seq, "turnout-example", np.random.default_rng(6), ss=1)
    truth = [json.loads(x) for x in (d / "truth.jsonl").read_text().splitlines()]
    assert truth[-1]["camera_chainage_m"] > 5.0  # standing 1.2 s, then 3.7 s at 0.8 m/s^2
    out = tmp_path / "r.jsonl"
    r = estimate("run", d, "--train-config", train, "--out", out, "--line", line_path, "--at", "T1:0",
                 "--fps", 10, "--odometry", d / "odometry.jsonl", "--odometry-sigma-m", 0.05, "--json")
    assert r.exit_code == 0, r.stderr
    s = json.loads(r.stdout)
    assert s["unplaced_frames"] == 0 and s["confirmed_tracks"] >= 1
    recs = [json.loads(x) for x in out.read_text().splitlines()]
    # T1 runs along ground x from the origin: the camera's x is its chainage, as the odometry (with its noise) has it
    assert [rec["camera"]["x_m"] for rec in recs] == pytest.approx([t["camera_chainage_m"] for t in truth], abs=0.1)
    assert all(rec["camera"]["along_sigma_m"] == 0.05 for rec in recs)
    # the target's cars in the ground frame do not move with the camera: placed from where the camera is, they
    # are where the truth has them; ranged as if it stood (``--at`` alone), they are off by its run (2 m and more)
    length_m, gap_m = GEOMETRY.car_length_m, GEOMETRY.car_gap_m

    def placing_error_m(records):
        """Over the frames the camera has run 2 m or more: the median of the best-placed seen car's miss."""
        worst = []
        for t, rec in zip(truth, records):
            tr = t["trains"][0]
            sign = np.sign(tr["front_chainage_m"] - tr["rear_chainage_m"])
            centres = [tr["front_chainage_m"] - sign * (i * (length_m + gap_m) + length_m / 2) for i in range(3)]
            seen = [min(abs(k["chainage_m"] - c) for c in centres) for k in rec["tracks"]
                    if k["confirmed"] and k["detection"] is not None]
            if t["camera_chainage_m"] >= 2.0 and seen:
                worst.append(min(seen))
        assert len(worst) >= 3
        return float(np.median(worst))
    assert placing_error_m(recs) < 0.3
    # estimate eval scores the run's tracks against the truth's cars, and its zones
    ev = json.loads(estimate("eval", out, "--truth", d / "truth.jsonl", "--json").stdout)
    # (the front car shows only a sliver between the image's top and pillar P1, both ends cut: it places no car
    # and confirms no track, where it once confirmed one standing still; the other two are tracked)
    assert "zones" in ev and ev["tracks"]["matched"] >= 20 and ev["tracks"]["cars"] == 2
    assert ev["tracks"]["id_switches"] == 0 and ev["tracks"]["speed_rmse_mps"] < 0.3  # the cars keep their train's pace
    standing = tmp_path / "standing.jsonl"
    assert estimate("run", d, "--train-config", train, "--out", standing, "--line", line_path, "--at", "T1:0",
                    "--fps", 10, "--json").exit_code == 0
    assert placing_error_m([json.loads(x) for x in standing.read_text().splitlines()]) > 0.7
    # a gap in the odometry: those frames have no place, their zones are unknown for it, the run goes on
    rows = [json.loads(x) for x in (d / "odometry.jsonl").read_text().splitlines()]
    gapped = tmp_path / "gapped.jsonl"
    gapped.write_text("".join(json.dumps(x) + "\n" for x in rows if not 2.0 < x["time_s"] < 2.8))
    r = estimate("run", d, "--train-config", train, "--out", out, "--line", line_path, "--at", "T1:0",
                 "--fps", 10, "--odometry", gapped, "--json")
    assert r.exit_code == 0, r.stderr
    recs = [json.loads(x) for x in out.read_text().splitlines()]
    gap = [rec for rec in recs if 2.0 <= rec["time_s"] <= 2.75]
    assert json.loads(r.stdout)["unplaced_frames"] == len(gap) == 8
    assert all("camera" not in rec and any("a gap of" in w for w in rec["warnings"]) for rec in gap)
    assert all(z["state"] != "clear" and "a gap of" in z["reason"] for rec in gap for z in rec["zones"]
               if z["state"] == "unknown")
    assert all("camera" in rec for rec in recs if rec not in gap)
    # odometry whose time runs backwards cannot mean anything: exit 1 naming the file, the line and the field
    bad = tmp_path / "bad.jsonl"
    bad.write_text('{"time_s": 0.0, "chainage_m": 0.0}\n{"time_s": -0.1, "chainage_m": 0.0}\n')
    r = estimate("run", d, "--train-config", train, "--out", tmp_path / "x.jsonl", "--line", line_path,
                 "--at", "T1:0", "--fps", 10, "--odometry", bad)
    assert r.exit_code == 1 and f"{bad}: line 2: time_s" in r.stderr and not (tmp_path / "x.jsonl").exists()
    assert estimate("run", d, "--train-config", train, "--out", out, "--odometry", bad).exit_code == 2


def test_the_window_heights_tolerance_enters_every_range_s_sigma_and_a_typical_radius_more(scene_dir):
    """Ranges scale with the window height: its sigma (the tolerance read as two sigmas) adds the range
    times its relative sigma in quadrature. A looser corner radius only adds."""
    import dataclasses

    f = sorted(scene_dir.glob("frame_*.jpg"))[0]
    base = STOCK[0]
    runs = {}
    for name, stock in (("exact", base), ("height", dataclasses.replace(base, window_height_tol_m=0.02)),
                        ("radius", dataclasses.replace(base, window_corner_radius_tol_m=0.06))):
        det = Estimator(EstimatorSettings(CAL, (stock,)), ClassicalSegmenter()).process(cv2.imread(str(f))).detections[0]
        runs[name] = (np.array([s["range_m"] for s in det["samples"]]), np.array([s["range_sigma_m"] for s in det["samples"]]))
    rng, s0 = runs["exact"]
    _, s_h = runs["height"]
    np.testing.assert_allclose(np.sqrt(s_h**2 - s0**2), rng * 0.01 / 0.793, rtol=0.02)
    _, s_r = runs["radius"]
    assert np.all(s_r >= s0 - 1e-9) and np.median(s_r - s0) > 0


def test_an_undecided_band_lists_each_stock_with_its_own_range_and_sigma(scene_dir):
    """Two stocks the band cannot tell apart (heights 2 % apart, the same windows): each candidate's range
    scales with its height, and its sigma holds its own height tolerance (0 for one, 0.04 m for the other)."""
    import dataclasses

    a = dataclasses.replace(STOCK[0], stock_id="a")
    b = dataclasses.replace(STOCK[0], stock_id="b", window_height_m=0.81, window_height_tol_m=0.04)
    f = sorted(scene_dir.glob("frame_*.jpg"))[0]
    det = Estimator(EstimatorSettings(CAL, (a, b)), ClassicalSegmenter()).process(cv2.imread(str(f))).detections[0]
    assert det["stock_confidence"] < 0.8
    c = {x["stock"]: x for x in det["candidates"]}
    assert c["b"]["range_m"] == pytest.approx(c["a"]["range_m"] * 0.81 / 0.793, rel=2e-3)
    rel_a = c["a"]["range_sigma_m"] / c["a"]["range_m"]
    rel_b = c["b"]["range_sigma_m"] / c["b"]["range_m"]
    assert rel_b**2 - rel_a**2 == pytest.approx((0.02 / 0.81) ** 2, rel=0.1)


@pytest.mark.parametrize("what", ["missing video", "missing image", "broken image", "wrong size"])
def test_a_run_in_which_no_frame_could_be_read_exits_1_naming_the_inputs(train, tmp_path, what):
    frame = tmp_path / "frame.png"
    if what == "broken image":
        frame.write_bytes(b"\x89PNG not really")
    elif what == "wrong size":
        cv2.imwrite(str(frame), np.zeros((100, 160, 3), np.uint8))
    given = tmp_path / "missing.mp4" if what == "missing video" else frame
    r = estimate("run", given, "--train-config", train, "--out", tmp_path / "r.jsonl", "--json")
    assert r.exit_code == 1, r.stdout
    line = r.stderr.strip().splitlines()[-1]
    assert "no frame could be ranged" in line and str(given) in line
    assert json.loads(r.stdout)["ok"] is False


def test_opencvs_own_warnings_do_not_reach_stderr(train, tmp_path):
    """The command's own line says what it could not read; OpenCV's warnings (imread_, findDecoder) stay off."""
    import subprocess
    import sys

    r = subprocess.run([sys.executable, "-c", "from estimator.cli import main; main()", "run", str(tmp_path / "none.png"),
                        "--train-config", str(train), "--out", str(tmp_path / "r.jsonl")],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 1
    assert "none.png" in r.stderr and "WARN" not in r.stderr and "imread_" not in r.stderr, r.stderr


def test_a_folder_of_folders_is_refused_naming_them(train, tmp_path):
    """A data set's images/ with train/ and test/ inside: one run reads one sequence, so it says which to name."""
    for sub in ("train", "test"):
        (tmp_path / "images" / sub).mkdir(parents=True)
        cv2.imwrite(str(tmp_path / "images" / sub / "a.jpg"), np.zeros((8, 8, 3), np.uint8))
    r = estimate("run", tmp_path / "images", "--train-config", train, "--out", tmp_path / "r.jsonl")
    assert r.exit_code == 1
    assert "subdirectories test, train" in r.stderr and "images" in r.stderr


def test_corrupt_frames_mid_stream_are_skipped_with_their_reason_and_counted(scene_dir, train, tmp_path):
    """Among good frames: a truncated JPEG, one with bits flipped, a zero-length file, a frame of another size,
    and a video cut short mid-frame. Each bad one is skipped with its reason or ranged if it still decodes;
    none stops the run, and no NaN or infinity reaches a record."""
    good = sorted(scene_dir.glob("frame_*.jpg"))
    data = good[0].read_bytes()
    rng = np.random.default_rng(4)
    flipped = bytearray(data)
    for k in rng.integers(600, len(data) - 10, 40):
        flipped[k] ^= 1 << int(rng.integers(0, 8))
    bad = {"a_truncated.jpg": data[: len(data) // 3], "b_flipped.jpg": bytes(flipped), "c_empty.jpg": b"",
           "d_small.png": cv2.imencode(".png", np.zeros((90, 160, 3), np.uint8))[1].tobytes()}
    for name, content in bad.items():
        (tmp_path / name).write_bytes(content)
    video = tmp_path / "e_cut.avi"
    w = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"MJPG"), 10, (1280, 720))
    for f in good:
        w.write(cv2.imread(str(f)))
    w.release()
    video.write_bytes(video.read_bytes()[: int(video.stat().st_size * 0.6)])  # cut mid-frame
    inputs = [good[0], *(tmp_path / n for n in bad), good[1], video, good[2]]
    out = tmp_path / "r.jsonl"
    r = estimate("run", *inputs, "--train-config", train, "--out", out, "--json", "--workers", "1")
    assert r.exit_code == 0, r.stderr
    s = json.loads(r.stdout)
    reasons = {x["source"].rsplit("/", 1)[-1]: x["reason"] for x in s["skipped"]}
    assert reasons["c_empty.jpg"] == "not a readable image"
    assert "d_small.png" in reasons and "1280x720" in reasons["d_small.png"]
    assert "a_truncated.jpg" in reasons or any("a_truncated" in json.loads(x)["source"] for x in out.read_text().splitlines())
    records = [json.loads(x) for x in out.read_text().splitlines()]
    assert s["frames"] == len(records) and s["frames"] + s["skipped_frames"] >= 3 + 1 + len(bad)
    assert {"frame_0000.jpg", "frame_0001.jpg", "frame_0002.jpg"} <= {x["source"].rsplit("/", 1)[-1] for x in records}
    assert "NaN" not in out.read_text() and "Infinity" not in out.read_text()


def test_a_results_reader_leaves_out_a_last_line_cut_short_and_refuses_a_broken_one_inside(tmp_path):
    from calib.errors import InputError
    from estimator.evaluate import read_jsonl

    p = tmp_path / "r.jsonl"
    p.write_text('{"frame": 0}\n{"frame": 1}\n{"frame": 2, "detec')
    assert read_jsonl(p) == [{"frame": 0}, {"frame": 1}]
    p.write_text('{"frame": 0}\n{"frame": 1, "det\n{"frame": 2}\n')
    with pytest.raises(InputError, match="r.jsonl:2"):
        read_jsonl(p)
    p.write_text('{"frame": 0}\n{"frame": 1}')  # a whole last record without its newline is still one
    assert read_jsonl(p) == [{"frame": 0}, {"frame": 1}]


def _without_timings(records):
    from estimator.records import without_timings

    return [without_timings(r) for r in records]


def test_a_resumed_run_writes_what_an_unbroken_one_does(tmp_path, train, fleet_dir):
    """Killed after 4 of 8 records (its fifth record half written): `--resume` cuts the partial line, brings the
    tracks and zones to where they were from the records, and goes on: the file is, record for record, the
    unbroken run's, timings apart; no frame lost or repeated."""
    scene = tmp_path / "scene"
    write_scene(scene, RIG, GEOMETRY, "single-car", 8, np.random.default_rng(3), fmt="jpg")
    line = fleet_dir / "lines" / "turnout-example.yaml"
    args = ["--train-config", train, "--line", line, "--at", "T1:0", "--fps", 4, "--json"]
    whole = tmp_path / "whole.jsonl"
    assert estimate("run", scene, "--out", whole, *args).exit_code == 0
    lines = whole.read_text().splitlines(keepends=True)
    assert len(lines) == 8 and any(json.loads(x)["tracks"] and json.loads(x)["tracks"][0]["confirmed"] for x in lines[:4])
    broken = tmp_path / "broken.jsonl"
    broken.write_text("".join(lines[:4]) + lines[4][: len(lines[4]) // 2])
    r = estimate("run", scene, "--out", broken, "--resume", *args)
    assert r.exit_code == 0, r.stderr
    got, want = ([json.loads(x) for x in p.read_text().splitlines()] for p in (broken, whole))
    assert [g["frame"] for g in got] == list(range(8)) and [g["seq"] for g in got] == list(range(8))
    assert _without_timings(got) == _without_timings(want)
    s = json.loads(r.stdout)
    assert s["frames"] == 8 and s["confirmed_tracks"] == json.loads(estimate("run", scene, "--out", whole, *args).stdout)["confirmed_tracks"]
    # resuming a finished run writes nothing more
    assert estimate("run", scene, "--out", broken, "--resume", *args).exit_code == 0
    assert _without_timings([json.loads(x) for x in broken.read_text().splitlines()]) == _without_timings(want)


def test_resume_refuses_live_sources_and_annotated_videos(train, tmp_path):
    r = estimate("run", "0", "--train-config", train, "--out", tmp_path / "r.jsonl", "--resume")
    assert r.exit_code == 2 and "live source" in r.stderr
    r = estimate("run", tmp_path, "--train-config", train, "--out", tmp_path / "r.jsonl", "--resume",
                 "--annotate", tmp_path / "a.mp4")
    assert r.exit_code == 2 and "annotated video" in r.stderr


def test_a_live_source_that_is_lost_is_reopened_with_backoff_heartbeats_going_on(monkeypatch):
    """Ends after 3 frames; the first reopening fails, the second works, and 3 frames more come; then it is
    gone for good. Each loss is said once, heartbeats come while it is away, and the run ends after the tries,
    saying so."""
    import estimator.sources as sources

    monkeypatch.setattr(sources, "RECONNECT_DELAYS_S", (0.2, 0.3))
    monkeypatch.setattr(sources, "RECONNECT_TRIES", 3)
    image = np.zeros((4, 4, 3), np.uint8)
    opened = []

    def reopen():
        opened.append(1)
        n = len(opened)
        return _opened(_FakeCamera(image, 0.05, 3), n in (1, 3))  # the first open and the third give frames

    frames = list(sources._live("rtsp://cam", 0, None, heartbeat_s=0.1, reopen=reopen))
    problems = [f.problem for f in frames if f.problem]
    lost = "the source was lost (it ended): reconnecting"
    assert problems.count(lost) == 2 and problems[-1] == "the source did not come back (3 tries)"
    assert set(problems) <= {"no frame from the source", lost, "the source did not come back (3 tries)"}
    assert len(opened) == 6 and len([f for f in frames if f.image is not None]) == 6
    assert any(f.heartbeat for f in frames) and [f.index for f in frames] == list(range(len(frames)))


def _opened(cam, opened=True):
    cam.isOpened = lambda: opened
    return cam


def test_heartbeats_go_on_while_a_lost_source_takes_long_to_reopen_and_a_reopening_that_raises_is_a_failed_try(
        monkeypatch):
    """The first reopening raises, the second takes 1.5 s to open (an RTSP open waits out its timeout): the
    heartbeats (every 0.1 s) do not stop while it opens; then its frames come."""
    import time

    import estimator.sources as sources

    monkeypatch.setattr(sources, "RECONNECT_DELAYS_S", (0.05,))
    monkeypatch.setattr(sources, "RECONNECT_TRIES", 3)
    image = np.zeros((4, 4, 3), np.uint8)
    opened = []

    def reopen():
        opened.append(time.perf_counter())
        if len(opened) == 2:
            raise RuntimeError("backend failed to open")
        if len(opened) == 3:
            time.sleep(1.5)
        return _opened(_FakeCamera(image, 0.02, 3), len(opened) in (1, 3))  # then gone for good

    frames = list(sources._live("rtsp://cam", 0, None, heartbeat_s=0.1, reopen=reopen))
    assert len(opened) == 3 + 3 and len([f for f in frames if f.image is not None]) == 6
    lost = next(k for k, f in enumerate(frames) if f.problem and "reconnecting" in f.problem)
    back = next(k for k, f in enumerate(frames) if k > lost and f.image is not None)
    beats = [f.time_s for f in frames[lost:back] if f.heartbeat]
    assert len(beats) >= 10 and max(np.diff(beats)) < 0.35  # 1.6 s away, a heartbeat every 0.1 s all along


def test_a_reopening_that_does_not_return_is_a_failed_try_and_what_it_opens_late_is_released(monkeypatch):
    """The first reopening hangs past the open timeout, then opens after all: that try failed, its capture is
    released unread, the next try waits for it to let the source go and then opens the source again."""
    import time

    import estimator.sources as sources

    monkeypatch.setattr(sources, "RECONNECT_DELAYS_S", (0.05,))
    monkeypatch.setattr(sources, "RECONNECT_TRIES", 4)
    monkeypatch.setattr(sources, "OPEN_TIMEOUT_S", 0.4)
    image = np.zeros((4, 4, 3), np.uint8)
    opened, released = [], []

    class Late(_FakeCamera):
        def release(self):
            released.append(time.perf_counter())

    def reopen():
        opened.append(time.perf_counter())
        if len(opened) == 2:  # hangs past the open timeout, then opens after all
            time.sleep(1.0)
            return _opened(Late(np.full((4, 4, 3), 255, np.uint8), 0.05, 100))
        return _opened(_FakeCamera(image, 0.05, 2), len(opened) in (1, 3))

    frames = list(sources._live("rtsp://cam", 0, None, heartbeat_s=0.1, reopen=reopen))
    got = [f.image for f in frames if f.image is not None]
    assert len(got) == 4 and all(g.max() == 0 for g in got)  # the first open's 2, the third's 2; none of Late's
    deadline = time.monotonic() + 5
    while not released and time.monotonic() < deadline:
        time.sleep(0.05)
    assert len(released) == 1 and released[0] <= opened[2]  # let go before the source was opened again


def test_a_lost_sources_reader_lets_its_capture_go_before_the_source_is_opened_again():
    """A stalled reader is stuck in a read when the source is found lost: the reopening waits for it to come
    back and release the capture (a camera device opens once its last reader has let it go)."""
    import time

    import estimator.sources as sources

    image = np.zeros((4, 4, 3), np.uint8)
    events = []

    class Stuck(_FakeCamera):
        def read(self):
            if self.i >= 2:
                time.sleep(1.2)  # stalled past the first reopening's delay, then back (the reader stops)
                return False, None
            return super().read()

        def release(self):
            events.append(("release", time.perf_counter()))

    def reopen():
        events.append(("open", time.perf_counter()))
        return _opened(Stuck(image, 0.01, 100))

    frames = list(sources._live("rtsp://cam", 0, 4, reopen=reopen, stall_s=0.2))
    assert len([f for f in frames if f.image is not None]) >= 2
    opens = [t for e, t in events if e == "open"]
    releases = [t for e, t in events if e == "release"]
    assert len(opens) >= 2 and releases and releases[0] <= opens[1]


def test_a_live_source_that_stalls_is_reopened():
    import estimator.sources as sources

    image = np.zeros((4, 4, 3), np.uint8)

    class Stalling(_FakeCamera):
        def read(self):
            if self.i >= 2:
                import time

                time.sleep(0.6)  # a stalled stream: nothing comes
                return False, None
            return super().read()

    made = []
    reopen = lambda: made.append(1) or _opened(Stalling(image, 0.01, 100))
    frames = list(sources._live("rtsp://cam", 0, 4, reopen=reopen, stall_s=0.3))
    assert "the source was lost (no frame for 0.3 s): reconnecting" in [f.problem for f in frames]
    assert len(made) >= 2 and len([f for f in frames if f.image is not None]) >= 2


def test_a_live_source_that_opens_and_ends_at_once_uses_up_its_tries(monkeypatch):
    """Every reopening succeeds, yet gives no frame: the tries count since its last frame, so the run ends."""
    import estimator.sources as sources

    monkeypatch.setattr(sources, "RECONNECT_DELAYS_S", (0.05,))
    monkeypatch.setattr(sources, "RECONNECT_TRIES", 4)
    image = np.zeros((4, 4, 3), np.uint8)
    opened = []
    frames = list(sources._live("rtsp://cam", 0, None, reopen=lambda: opened.append(1) or
                                _opened(_FakeCamera(image, 0.01, 2 if len(opened) == 1 else 0))))
    assert [f.problem for f in frames if f.problem][-1] == "the source did not come back (4 tries)"
    assert len(opened) == 5 and len([f for f in frames if f.image is not None]) == 2


def test_a_slow_frame_of_a_live_source_is_no_stall():
    """Ranging a frame takes longer than the stall time, but the source goes on delivering: nothing is lost."""
    import time

    import estimator.sources as sources

    image = np.zeros((4, 4, 3), np.uint8)
    got = []
    for fr in sources._live("rtsp://cam", 0, 4, reopen=lambda: _opened(_FakeCamera(image, 0.02, 100)), stall_s=0.2):
        got.append(fr)
        time.sleep(0.4)  # each frame ranged for twice the stall time
    assert [f.problem for f in got] == [None] * 4 and all(f.image is not None for f in got)


def test_the_frames_inputs_hold_are_counted_for_the_progress_bar(scene_dir, tmp_path):
    from estimator.sources import frame_total

    good = sorted(scene_dir.glob("frame_*.jpg"))
    video = tmp_path / "v.avi"
    w = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"MJPG"), 10, (1280, 720))
    for f in good:
        w.write(cv2.imread(str(f)))
    w.release()
    assert frame_total([str(scene_dir)]) == len(good) == 3
    assert frame_total([str(scene_dir), str(video)]) == 6 and frame_total([str(video)], max_frames=2) == 2
    assert frame_total(["0"]) is None and frame_total([str(scene_dir), "rtsp://cam/1"]) is None
