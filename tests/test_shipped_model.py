"""The shipped segmentation model: present, documented, the default, and finding bands it never saw."""

import json

import cv2
import numpy as np
import pytest

from estimator.bandgeometry import Calibration
from estimator.evaluate import score_scene
from estimator.learned import MODEL_CARD, MODEL_FILE, SHIPPED_MODEL_DIR, ModelSegmenter
from estimator.pipeline import Estimator, EstimatorSettings
from estimator.segment import make_segmenter
from estimator.stock import StockCandidate
from sim.dataset import write_scene
from sim.rig import default_rig
from sim.scene import TrainGeometry

GEOMETRY = TrainGeometry(window_height_m=0.793)
STOCK = (StockCandidate.of("mtr-m-train-twl", GEOMETRY),)


def test_the_model_ships_small_with_its_card():
    onnx = SHIPPED_MODEL_DIR / MODEL_FILE
    assert onnx.is_file() and onnx.stat().st_size < 5_000_000
    card = json.loads((SHIPPED_MODEL_DIR / MODEL_CARD).read_text())
    assert {"data", "command", "seed", "training_s", "date", "epochs_run", "test", "input_hw"} <= set(card)
    assert card["training_s"] <= 3900  # trained in about an hour or less on 2 cores
    text = (SHIPPED_MODEL_DIR / "MODEL_CARD.md").read_text()
    assert "make model" in text and card["date"][:10] in text


@pytest.mark.parametrize("pitch, preset", [(8.0, "glare"), (5.0, "windows-only")])
def test_the_shipped_model_finds_and_ranges_bands_it_never_saw(tmp_path, pitch, preset):
    rig = default_rig(pitch)
    write_scene(tmp_path, rig, GEOMETRY, preset, 3, np.random.default_rng(101), fmt="jpg")
    seg = make_segmenter(f"model:{SHIPPED_MODEL_DIR}")
    assert isinstance(seg, ModelSegmenter)
    est = Estimator(EstimatorSettings(Calibration(rig.camera, rig.pitch_rad, rig.roll_rad), STOCK), seg)
    res = [{"source": str(f), "detections": est.process(cv2.imread(str(f)))[0]} for f in sorted(tmp_path.glob("frame_*.jpg"))]
    s = score_scene(tmp_path / "truth.jsonl", res)
    assert s["recall"] >= 0.75 and s["false_positives"] == 0
    assert s["rmse_m"] < (0.15 if pitch == 8.0 else 0.5)


def test_no_band_in_a_dark_tunnel_with_lamps():
    img = np.full((720, 1280, 3), 6, np.uint8)
    for u in (200, 640, 1100):  # wall lamps and a head-on train's lights
        cv2.circle(img, (u, 300), 9, (255, 255, 255), -1)
    cv2.circle(img, (600, 420), 14, (250, 250, 255), -1)
    cv2.circle(img, (680, 420), 14, (250, 250, 255), -1)
    assert ModelSegmenter(SHIPPED_MODEL_DIR).segment(img) == []


def test_far_cars_the_network_merges_are_cut_at_the_dip_of_light_between_them():
    """Windows-only preset at 5 deg, cars at 98 and 120 m: one instance; the blur fills the gap's edges, not its dark."""
    from sim.presets import preset_sequence
    from sim.turnout import render_scene

    rig = default_rig(5.0)
    scene, sensor = preset_sequence("windows-only", rig, GEOMETRY, 40, np.random.default_rng(7))[38]
    frame = render_scene(rig, scene, np.random.default_rng(7), ss=2, sensor=sensor)
    image = cv2.GaussianBlur(frame.image, (0, 0), 0.8)  # a softer lens: the gap's edges blur shut
    seg = make_segmenter(f"model:{SHIPPED_MODEL_DIR}")
    assert len(seg.segment(image)) == 1 and len(frame.instances) == 2
    cal = Calibration(rig.camera, rig.pitch_rad, rig.roll_rad)
    dets = Estimator(EstimatorSettings(cal, STOCK), seg).process(image).detections
    assert len(dets) == 2
    for d, t in zip(sorted(x["range_m"] for x in dets), sorted(i["range_m_median"] for i in frame.instances)):
        assert d == pytest.approx(t, rel=0.03)


def _far_car_frame():
    """Single-car preset at 5 deg, the car at 97 m seen along its side: one lit parallelogram, 14 px wide."""
    from sim.presets import preset_sequence
    from sim.turnout import render_scene

    rig = default_rig(5.0)
    scene, sensor = preset_sequence("single-car", rig, GEOMETRY, 40, np.random.default_rng(7))[37]
    return rig, render_scene(rig, scene, np.random.default_rng(7), ss=2, sensor=sensor)


def test_a_far_car_the_network_misses_is_found_by_the_second_look_and_ranged():
    rig, frame = _far_car_frame()
    assert len(frame.instances) == 1
    assert ModelSegmenter(SHIPPED_MODEL_DIR, second=False).segment(frame.image) == []  # taken for a lamp
    seg = ModelSegmenter(SHIPPED_MODEL_DIR)
    found = seg.segment(frame.image)
    assert len(found) == 1 and found[0].second_look
    settings = EstimatorSettings(Calibration(rig.camera, rig.pitch_rad, rig.roll_rad), STOCK,
                                 camera_height_above_rail_m=rig.height_above_rail_m)
    dets = Estimator(settings, seg).range(frame.image, found).detections
    assert len(dets) == 1
    assert dets[0]["range_m"] == pytest.approx(frame.instances[0]["range_m_median"], rel=0.03)
    # without the camera's height above the rail, nothing tells it from a lamp: not reported
    settings = EstimatorSettings(settings.calibration, STOCK)
    assert Estimator(settings, seg).range(frame.image, found).detections == []


def test_a_lamp_the_size_of_a_far_window_at_the_horizon_is_not_a_band():
    from estimator.segment import second_look

    rig = default_rig(5.0)
    img = np.random.default_rng(0).integers(0, 12, (720, 1280, 3)).astype(np.uint8)
    horizon = int(round(rig.camera.cy - rig.camera.fy * np.tan(rig.pitch_rad)))
    img[horizon - 12:horizon + 5, 520:531] = 210  # lit, not saturated, 11 x 17 px: a far window's size
    found = second_look(img, [])
    assert len(found) == 1 and found[0].second_look
    settings = EstimatorSettings(Calibration(rig.camera, rig.pitch_rad, rig.roll_rad), STOCK,
                                 camera_height_above_rail_m=rig.height_above_rail_m)
    assert Estimator(settings, ModelSegmenter(SHIPPED_MODEL_DIR)).process(img).detections == []
    # what a segmenter claims, and what is wider than a far car, the second look leaves alone
    assert second_look(img, found) == []
    img[horizon + 40:horizon + 60, 300:360] = 210
    assert len(second_look(img, [])) == 1


def test_the_parts_of_a_second_look_band_are_second_look_bands_and_a_join_with_the_networks_is_the_networks():
    from dataclasses import replace

    from estimator.segment import instance_from_polygon, merge_instances, split_instance

    box = np.array([[100.0, 50.0], [139.0, 50.0], [139.0, 80.0], [100.0, 80.0]])
    seen = replace(instance_from_polygon(box, (720, 1280), 0.5), second_look=True)
    assert all(p.second_look for p in split_instance(seen, 120, (720, 1280)))
    network = instance_from_polygon(box + [60.0, 0.0], (720, 1280), 0.9)
    assert merge_instances(seen, seen, (720, 1280)).second_look
    assert not merge_instances(seen, network, (720, 1280)).second_look
