"""Running users' Ultralytics YOLOv8-seg ONNX exports: the decoding, checked without Ultralytics.

A small torch module with exactly the export's output layout (boxes, class
scores, mask coefficients; mask prototypes) is exported to ONNX; the
segmenter's decoding is checked against a plain reference written here.
"""

import numpy as np
import onnx
import pytest
import torch
import torch.nn.functional as F

from conftest import run_cli
from estimator.cli import app
from estimator.segment import make_segmenter
from estimator.yolov8 import YoloV8Segmenter, letterbox

# the TorchScript-based exporter (dynamo=False) is the one torch 2.13 runs without onnxscript
pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning")

IN_HW = (320, 320)
NC, NM, N = 2, 32, 64


def _outputs(seed=0):
    """Fixed raw outputs: a few strong class-0 boxes (two overlapping), class-1 boxes, weak ones."""
    rng = np.random.default_rng(seed)
    pred = np.zeros((4 + NC + NM, N), np.float32)
    pred[0] = rng.uniform(40, 280, N)  # centre x
    pred[1] = rng.uniform(100, 220, N)  # centre y
    pred[2] = rng.uniform(20, 120, N)
    pred[3] = rng.uniform(10, 40, N)
    pred[4:4 + NC] = rng.uniform(0.0, 0.2, (NC, N))  # mostly below conf
    pred[4, :5] = [0.9, 0.85, 0.6, 0.3, 0.26]  # class 0
    pred[0:4, 1] = pred[0:4, 0] + [3, 2, 0, 0]  # overlaps box 0: suppressed
    pred[5, 5:8] = 0.95  # class 1: not ours
    pred[4 + NC:] = rng.normal(0, 1, (NM, N))
    protos = rng.normal(0, 1, (NM, IN_HW[0] // 4, IN_HW[1] // 4)).astype(np.float32)
    protos = F.avg_pool2d(torch.from_numpy(protos)[None], 5, 1, 2)[0].numpy() * 3  # smooth blobs
    return pred[None], protos[None]


class FakeYoloSeg(torch.nn.Module):
    def __init__(self):
        super().__init__()
        pred, protos = _outputs()
        self.register_buffer("pred", torch.from_numpy(pred))
        self.register_buffer("protos", torch.from_numpy(protos))

    def forward(self, x):
        z = x.mean() * 0.0  # the outputs depend on the input only nominally
        return self.protos + z, self.pred + z  # prototypes first: the decoder must go by shape


@pytest.fixture(scope="module")
def model_path(tmp_path_factory):
    path = tmp_path_factory.mktemp("yolo") / "best.onnx"
    torch.onnx.export(FakeYoloSeg(), torch.zeros(1, 3, *IN_HW), str(path), input_names=["images"],
                      output_names=["output1", "output0"], dynamo=False, opset_version=17)
    m = onnx.load(str(path))
    entry = m.metadata_props.add()
    entry.key, entry.value = "names", "{0: 'window_band', 1: 'door'}"
    onnx.save(m, str(path))
    return path


def _iou(a, b):
    x0, y0 = max(a[0], b[0]), max(a[1], b[1])
    x1, y1 = min(a[2], b[2]), min(a[3], b[3])
    inter = max(x1 - x0, 0) * max(y1 - y0, 0)
    return inter / ((a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - inter)


def _reference(frame_hw, conf=0.25, iou=0.7, cls=0):
    """The decoding written out plainly (loops, torch interpolation)."""
    pred, protos = _outputs()
    pred, protos = pred[0], protos[0]
    h, w = frame_hw
    r = min(IN_HW[0] / h, IN_HW[1] / w)
    nh, nw = round(h * r), round(w * r)
    top, left = round((IN_HW[0] - nh) / 2 - 0.1), round((IN_HW[1] - nw) / 2 - 0.1)
    cand = []
    for i in range(N):
        scores = pred[4:4 + NC, i]
        if int(np.argmax(scores)) == cls and scores.max() >= conf:
            cx, cy, bw, bh = pred[:4, i]
            cand.append((float(scores.max()), i, [cx - bw / 2, cy - bh / 2, cx + bw / 2, cy + bh / 2]))
    cand.sort(key=lambda c: -c[0])
    kept = []
    for c in cand:
        if all(_iou(c[2], k[2]) <= iou for k in kept):
            kept.append(c)
    out = []
    for score, i, box in kept:
        logit = np.einsum("c,chw->hw", pred[4 + NC:, i], protos)
        mh, mw = logit.shape
        ys, xs = np.mgrid[0:mh, 0:mw]
        s = mw / IN_HW[1]
        logit = logit * ((xs >= box[0] * s) & (xs < box[2] * s) & (ys >= box[1] * s) & (ys < box[3] * s))
        up = F.interpolate(torch.from_numpy(logit)[None, None].float(), size=IN_HW, mode="bilinear", align_corners=False)
        crop = up[..., top:top + nh, left:left + nw]
        full = F.interpolate(crop, size=(h, w), mode="bilinear", align_corners=False)[0, 0].numpy()
        out.append((score, (np.array(box) - [left, top, left, top]) / r, full > 0))
    return out


def test_decoding_matches_the_reference(model_path):
    seg = YoloV8Segmenter(model_path)
    assert seg.input_hw == IN_HW and seg.names == {0: "window_band", 1: "door"}
    frame = np.full((720, 1280, 3), 40, np.uint8)
    got = seg.segment(frame)
    ref = [r for r in _reference((720, 1280)) if r[2].sum() >= 3]
    assert len(ref) == 4  # boxes 0, 2, 3, 4: box 1 suppressed, 5-7 another class, the rest too weak
    assert len(got) == len(ref)
    for inst, (score, box, mask) in zip(got, ref):
        assert inst.score == pytest.approx(score, abs=1e-6)
        full = np.zeros(mask.shape, bool)
        u0, v0, u1, v1 = inst.box
        full[v0:v1, u0:u1] = inst.mask
        assert (full & mask).sum() / (full | mask).sum() > 0.99


def test_thresholds_class_choice_and_letterbox(model_path):
    assert len(YoloV8Segmenter(model_path, conf=0.5).segment(np.zeros((720, 1280, 3), np.uint8))) == 2
    assert len(YoloV8Segmenter(model_path, iou=0.99).segment(np.zeros((720, 1280, 3), np.uint8))) == 5
    assert len(YoloV8Segmenter(model_path, class_="door").segment(np.zeros((720, 1280, 3), np.uint8))) == 3
    x, lb = letterbox(np.zeros((720, 1280, 3), np.uint8), IN_HW)
    assert x.shape == (1, 3, 320, 320) and lb.pad_x == 0 and lb.pad_y == 70
    assert x[0, :, 0, 0] == pytest.approx([114 / 255] * 3)  # the padding is grey 114


def test_cli_takes_a_yolov8_model_and_refuses_a_bad_one(model_path, tmp_path):
    assert make_segmenter(f"yolov8:{model_path}").name == "yolov8"
    bad = tmp_path / "bad.onnx"
    bad.write_bytes(b"not onnx")
    r = run_cli(app, "estimate", ["run", "x.jpg", "--train-config", "t.yaml", "--out", str(tmp_path / "r.jsonl"),
                                  "--segmenter", f"yolov8:{bad}"])
    assert r.exit_code == 1 and "bad.onnx" in r.stderr
