"""Our learned segmenter: a tiny training smoke test, export, inference; the targets it learns."""

import json

import cv2
import numpy as np
import pytest

from conftest import run_cli
from estimator.cli import app
from estimator.learned import SHIPPED_MODEL_DIR, ModelSegmenter, instances_from_maps
from estimator.segment import make_segmenter
from estimator.train import targets
from sim.dataset import write_scene
from sim.rig import default_rig
from sim.scene import TrainGeometry

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning")


def estimate(*args):
    return run_cli(app, "estimate", [str(a) for a in args])


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    out = tmp_path_factory.mktemp("yolo")
    write_scene(out, default_rig(8.0), TrainGeometry(window_height_m=0.793), "parallel", 6, np.random.default_rng(1),
                fmt="yolo")
    return out


def test_targets_are_the_band_and_what_separates_two_cars():
    ids = np.zeros((40, 80), np.uint16)
    ids[10:30, 4:38] = 1
    ids[10:30, 38:76] = 2  # two cars touching
    t = targets(ids)
    assert t.shape == (2, 20, 40)
    band, outline = t
    assert band[5:15, 2:38].all()
    assert outline[5:15, 18:20].any()  # where the cars touch
    assert not outline[8:12, 5:15].any()  # inside a car
    assert not outline[5, 2:15].any() and not outline[5:15, 2].any()  # a band's outer border is no separator
    core = band.astype(bool) & ~outline.astype(bool)
    inst = instances_from_maps(band * 0.9, outline * 0.9, (40, 80))
    assert len(inst) == 2 and core.sum() > 0


def test_training_smoke_export_inference_and_resume(dataset, tmp_path):
    out = tmp_path / "model"
    r = estimate("train", "--data", dataset, "--out", out, "--epochs", 2, "--imgsz", 160, "--batch", 2,
                 "--max-steps", 2, "--json")
    assert r.exit_code == 0, r.stderr
    card = json.loads(r.stdout)
    assert card["epochs_run"] == 2 and card["input_hw"] == [88, 160] and card["seed"] == 0
    assert (out / "model.onnx").is_file() and (out / "metrics.csv").is_file() and (out / "curves.png").is_file()
    assert len((out / "metrics.csv").read_text().splitlines()) == 3
    seg = make_segmenter(f"model:{out}")
    assert isinstance(seg, ModelSegmenter) and seg.inner_hw == (88, 160)
    assert seg.input_hw == (88 + 2 * seg.margin_px[1], 160 + 2 * seg.margin_px[0])
    band, outline = seg.maps(np.zeros((720, 1280, 3), np.uint8))
    assert band.shape == outline.shape == (44, 80)  # over the frame alone, at half the input's resolution
    frame = np.zeros((720, 1280, 3), np.uint8)
    assert isinstance(seg.segment(frame), list)
    # resume continues where the run stopped
    r = estimate("train", "--data", dataset, "--out", out, "--epochs", 3, "--imgsz", 160, "--batch", 2,
                 "--max-steps", 2, "--resume", "--json")
    assert r.exit_code == 0, r.stderr
    assert json.loads(r.stdout)["epochs_run"] == 3


def test_training_is_deterministic_with_a_seed(dataset, tmp_path):
    losses = []
    for k in range(2):
        out = tmp_path / f"m{k}"
        assert estimate("train", "--data", dataset, "--out", out, "--epochs", 1, "--imgsz", 128, "--batch", 2,
                        "--max-steps", 2).exit_code == 0
        losses.append((out / "metrics.csv").read_text().splitlines()[1].split(",")[1])
    assert losses[0] == losses[1]


def test_missing_model_and_missing_data_are_refused(tmp_path):
    r = estimate("run", "x.jpg", "--train-config", "t.yaml", "--out", tmp_path / "r.jsonl", "--segmenter",
                 f"model:{tmp_path}")
    assert r.exit_code == 1 and "model.onnx" in r.stderr
    r = estimate("train", "--data", tmp_path, "--out", tmp_path / "m")
    assert r.exit_code == 1 and "images" in r.stderr


def test_several_datasets_pool_their_splits_and_a_time_limit_stops_training(dataset, tmp_path):
    out = tmp_path / "model"
    r = estimate("train", "--data", dataset, "--data", dataset, "--out", out, "--epochs", 5, "--imgsz", 128,
                 "--batch", 2, "--max-steps", 1, "--time-limit-min", 1e-5, "--json")
    assert r.exit_code == 0, r.stderr
    card = json.loads(r.stdout)
    one = {s: len(list((dataset / "images" / s).iterdir())) for s in ("train", "val", "test")}
    assert card["frames"] == {s: 2 * n for s, n in one.items()}
    assert card["data"] == [str(dataset), str(dataset)]
    assert card["epochs_run"] == 1 and "time limit" in r.stderr  # no second epoch starts past the limit


def test_a_coarse_instance_is_snapped_to_the_bands_lit_pixels():
    from estimator.learned import snap_to_image
    from estimator.segment import instance_from_mask

    img = np.full((120, 200, 3), 12, np.uint8)
    band = np.zeros((120, 200), bool)
    band[40:60, 50:150] = True
    img[band] = 180
    cv2.circle(img, (160, 50), 6, (255, 255, 255), -1)  # a headlight beside the band, saturated
    coarse = np.zeros_like(band)
    coarse[36:64, 46:166] = True  # the network's mask: several pixels too large, over the light
    snapped = snap_to_image(instance_from_mask(coarse, (0, 0), 0.9), img, 6)
    got = np.zeros_like(band)
    u0, v0, u1, v1 = snapped.box
    got[v0:v1, u0:u1] = snapped.mask
    iou = (got & band).sum() / (got | band).sum()
    assert iou > 0.97 and snapped.score == 0.9
    dim = np.full_like(img, 12)  # nothing to threshold: the instance stays as it was
    same = snap_to_image(instance_from_mask(coarse, (0, 0), 0.9), dim, 6)
    assert same.box == (46, 36, 166, 64)


def test_the_frame_is_mirrored_into_the_inputs_margins():
    from estimator.learned import preprocess

    frame = np.random.default_rng(0).integers(0, 255, (72, 128, 3), np.uint8)
    x = preprocess(frame, (40, 72), (4, 2))[0]  # the frame at 64x36 inside 4 + 4 columns and 2 + 2 rows
    inner = preprocess(frame, (36, 64))[0]
    assert x.shape == (3, 40, 72)
    np.testing.assert_array_equal(x[:, 2:-2, 4:-4], inner)
    np.testing.assert_array_equal(x[:, 2:-2, 3], inner[:, :, 1])  # mirrored about the edge column
    np.testing.assert_array_equal(x[:, 1, 4:-4], inner[:, 1])


def test_frames_are_halved_by_pixel_areas_then_resized_bilinear_for_the_network():
    from estimator.learned import downscale

    frame = np.random.default_rng(1).integers(0, 255, (720, 1280, 3), np.uint8)
    half = cv2.resize(frame, (640, 360), interpolation=cv2.INTER_AREA)
    np.testing.assert_array_equal(downscale(frame, (480, 272)), cv2.resize(half, (480, 272), interpolation=cv2.INTER_LINEAR))
    np.testing.assert_array_equal(downscale(frame, (320, 180)), cv2.resize(half, (320, 180), interpolation=cv2.INTER_AREA))
    assert downscale(frame, (1280, 720)) is frame
    assert downscale(frame, (1400, 800)).shape == (800, 1400, 3)  # larger: bilinear
    # a flat frame stays flat (no ringing, no offset from the two steps)
    flat = np.full((720, 1280, 3), 77, np.uint8)
    assert np.all(downscale(flat, (480, 272)) == 77)


def test_a_segmenter_sent_to_a_worker_runs_its_network_on_one_thread():
    import pickle

    seg = ModelSegmenter(SHIPPED_MODEL_DIR, threads=2)
    assert seg.session.get_session_options().intra_op_num_threads == 2
    worker = pickle.loads(pickle.dumps(seg))  # what a worker process of `estimate run --workers N` gets
    assert worker.session.get_session_options().intra_op_num_threads == 1
    frame = np.zeros((720, 1280, 3), np.uint8)
    np.testing.assert_array_equal(worker.maps(frame)[0], seg.maps(frame)[0])


def test_a_network_started_from_an_exported_model_computes_what_it_computes():
    import onnxruntime as ort
    import torch

    from estimator.net import BandNet, freeze_norm_statistics, load_onnx_weights

    path = SHIPPED_MODEL_DIR / "model.onnx"
    sess = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    shape = sess.get_inputs()[0].shape
    x = np.random.default_rng(0).random((1, 3, shape[2], shape[3]), dtype=np.float32)
    want = sess.run(None, {sess.get_inputs()[0].name: x})[0]
    net = BandNet(16)
    load_onnx_weights(net, path)
    net.train()
    freeze_norm_statistics(net)  # as fine-tuning trains it: the statistics held
    with torch.no_grad():
        got = net(torch.from_numpy(x)).numpy()
    np.testing.assert_allclose(got, want, atol=2e-4)
    with pytest.raises(ValueError, match="folded convolutions|convolution 0 is"):
        load_onnx_weights(BandNet(8), path)


def test_fine_tuning_from_an_exported_model_starts_from_it(dataset, tmp_path):
    first = tmp_path / "a"
    assert estimate("train", "--data", dataset, "--out", first, "--epochs", 1, "--imgsz", 160, "--batch", 2,
                    "--max-steps", 2).exit_code == 0
    r = estimate("train", "--data", dataset, "--out", tmp_path / "b", "--epochs", 1, "--imgsz", 160, "--batch", 2,
                 "--max-steps", 2, "--init", first / "model.onnx", "--lr", "1e-6", "--json")
    assert r.exit_code == 0, r.stderr
    assert "starting from" in r.stderr
    # at a learning rate of about nothing the weights stay what they were: the same maps
    a, b = (make_segmenter(f"model:{d}").maps(np.full((720, 1280, 3), 40, np.uint8))[0] for d in (first, tmp_path / "b"))
    np.testing.assert_allclose(a, b, atol=1e-3)
    scratch = tmp_path / "c"  # (from scratch, another seed's start: other maps)
    assert estimate("train", "--data", dataset, "--out", scratch, "--epochs", 1, "--imgsz", 160, "--batch", 2,
                    "--max-steps", 2, "--seed", 1).exit_code == 0
    assert np.abs(make_segmenter(f"model:{scratch}").maps(np.full((720, 1280, 3), 40, np.uint8))[0] - a).max() > 1e-3
