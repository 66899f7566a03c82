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
from estimator.yolov8 import YoloV8Segmenter, decode_yolov8_seg, letterbox, nms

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


def test_a_segmenter_sent_to_a_worker_keeps_its_settings_and_runs_on_one_thread(model_path):
    """What a worker process of `estimate run --workers N` gets: the same model, thresholds and class
    (door: 3 instances, where the default class gives 4), its network on one thread."""
    import pickle

    seg = YoloV8Segmenter(model_path, conf=0.3, iou=0.6, class_="door", threads=2)
    assert seg.session.get_session_options().intra_op_num_threads == 2
    worker = pickle.loads(pickle.dumps(seg))
    assert type(worker) is YoloV8Segmenter and worker.session is not seg.session
    assert (str(worker.path), worker.conf, worker.iou, worker.class_index) == (str(model_path), 0.3, 0.6, 1)  # door
    assert worker.session.get_session_options().intra_op_num_threads == 1
    frame = np.zeros((720, 1280, 3), np.uint8)
    got, want = worker.segment(frame), seg.segment(frame)
    assert len(got) == len(want) == 3 and len(pickle.loads(pickle.dumps(YoloV8Segmenter(model_path))).segment(frame)) == 4
    for a, b in zip(got, want):
        assert a.score == pytest.approx(b.score, abs=1e-6) and a.box == b.box and np.array_equal(a.mask, b.mask)


def test_cli_takes_a_yolov8_model_and_refuses_a_bad_one(model_path, tmp_path):
    assert make_segmenter(f"yolov8:{model_path}").name == "yolov8"
    bad = tmp_path / "bad.onnx"
    bad.write_bytes(b"not onnx")
    r = run_cli(app, "estimate", ["run", "x.jpg", "--train-config", "t.yaml", "--out", str(tmp_path / "r.jsonl"),
                                  "--segmenter", f"yolov8:{bad}"])
    assert r.exit_code == 1 and "bad.onnx" in r.stderr


# ---------------------------------------------------------------- a non-square input, a painted mask
#
# The prototypes paint known rectangles (logit +1 inside, -1 outside), one candidate's coefficients
# pick them, and its box holds one rectangle (R1) with a margin while the others (R2-R5, right of,
# below, left of and above the box) lie outside it: Ultralytics' crop leaves R1 alone. Where a crossing of +1 and -1
# lies is exact through both bilinear resizes (half a prototype pixel from each centre: the
# prototype pixels' edges), so the expected mask is R1's rectangle carried back through the
# letterbox by hand, the pixels whose centre it holds. A crop in the wrong scale on either axis
# cuts R1 or lets another in; a wrong letterbox offset moves the mask by the padding.

PAINT_HW = (384, 640)  # network input H, W: not square


def _painted_outputs(proto_hw):
    """Raw outputs: candidate 0 (class 0, 0.9) with box x 200-440, y 120-240 input px; others not ours."""
    H, W = PAINT_HW
    mh, mw = proto_hw
    ky, kx = H / mh, W / mw  # input pixels per prototype pixel
    pred = np.zeros((4 + NC + NM, 4), np.float32)
    pred[:4, 0] = [320, 180, 240, 120]  # centre x, centre y, width, height: x 200-440, y 120-240
    pred[4, 0] = 0.9
    pred[:4, 1] = [100, 300, 60, 40]
    pred[5, 1] = 0.95  # class 1
    pred[:4, 2:] = [[500], [60], [40], [20]]
    pred[4, 2:] = 0.1  # below conf
    pred[4 + NC, :] = 1.0  # every candidate's mask is prototype 0
    field = -np.ones((mh, mw), np.float32)
    rects_in = {"R1": (224, 400, 136, 216),  # inside the box
                "R2": (460, 560, 136, 216), "R3": (224, 400, 264, 336),  # right of it, below it
                "R4": (120, 180, 136, 216), "R5": (224, 400, 64, 104)}  # left of it, above it
    for x0, x1, y0, y1 in rects_in.values():  # input pixel edges, on prototype pixel edges
        field[round(y0 / ky):round(y1 / ky), round(x0 / kx):round(x1 / kx)] = 1.0
    protos = np.zeros((NM, mh, mw), np.float32)
    protos[0] = field
    protos[1:] = np.random.default_rng(3).normal(0, 1, (NM - 1, mh, mw))  # coefficients 0: must not matter
    return pred[None], protos[None], rects_in


class _Painted(torch.nn.Module):
    def __init__(self, pred, protos):
        super().__init__()
        self.register_buffer("pred", torch.from_numpy(pred))
        self.register_buffer("protos", torch.from_numpy(protos))

    def forward(self, x):
        z = x.mean() * 0.0
        return self.pred + z, self.protos + z


def _export(module, path):
    torch.onnx.export(module, torch.zeros(1, 3, *PAINT_HW), str(path), input_names=["images"],
                      output_names=["output0", "output1"], dynamo=False, opset_version=17)
    return path


@pytest.fixture(scope="module")
def painted_models(tmp_path_factory):
    """Two exports at 384 x 640: prototypes at a quarter (Ultralytics' layout), and at an eighth of H."""
    d = tmp_path_factory.mktemp("painted")
    out = {}
    for name, proto_hw in (("quarter", (96, 160)), ("uneven", (48, 160))):
        pred, protos, rects = _painted_outputs(proto_hw)
        out[name] = (_export(_Painted(pred, protos), d / f"{name}.onnx"), rects)
    return out


def _frame_rect(rect_in, frame_hw):
    """An input-pixel rectangle (x0, x1, y0, y1 edges) carried into the frame, by hand: the letterbox's inverse."""
    fh, fw = frame_hw
    H, W = PAINT_HW
    r = min(H / fh, W / fw)
    pad_x, pad_y = (W - fw * r) / 2, (H - fh * r) / 2  # the frames here fit with whole, even padding
    x0, x1, y0, y1 = rect_in
    return (x0 - pad_x) / r, (x1 - pad_x) / r, (y0 - pad_y) / r, (y1 - pad_y) / r


def _centres_in(rect, frame_hw):
    x0, x1, y0, y1 = rect
    cy, cx = np.mgrid[0:frame_hw[0], 0:frame_hw[1]] + 0.5  # pixel centres, edges at integers
    return (cx > x0) & (cx < x1) & (cy > y0) & (cy < y1)


def _full_mask(inst, frame_hw):
    full = np.zeros(frame_hw, bool)
    u0, v0, u1, v1 = inst.box
    full[v0:v1, u0:u1] = inst.mask
    return full


# frame 720 x 1280 into 384 x 640: scale 1/2, 12 px of grey above and below; 768 x 1024: 1/2, 64 px left and right
@pytest.mark.parametrize("model, frame_hw, pads", [("quarter", (720, 1280), (0, 12)), ("quarter", (768, 1024), (64, 0)),
                                                   ("uneven", (720, 1280), (0, 12))])
def test_a_non_square_input_gives_the_painted_mask_where_the_letterbox_puts_it(painted_models, model, frame_hw, pads):
    path, rects = painted_models[model]
    seg = YoloV8Segmenter(path)
    assert seg.input_hw == PAINT_HW
    frame = np.full((*frame_hw, 3), 30, np.uint8)
    x, lb = letterbox(frame, PAINT_HW)
    assert x.shape == (1, 3, *PAINT_HW) and (lb.pad_x, lb.pad_y) == pads and lb.scale == 0.5
    got = seg.segment(frame)
    assert len(got) == 1 and got[0].score == pytest.approx(0.9)
    mask = _full_mask(got[0], frame_hw)
    r1 = _frame_rect(rects["R1"], frame_hw)
    want = _centres_in(r1, frame_hw)
    # by hand for the first frame: R1 is input x 224-400, y 136-216 -> frame x 448-800, y (136-12)*2 = 248 to 408
    if frame_hw == (720, 1280):
        assert r1 == (448, 800, 248, 408)
    rows, cols = np.flatnonzero(mask.any(1)), np.flatnonzero(mask.any(0))
    assert (cols[0], cols[-1] + 1, rows[0], rows[-1] + 1) == r1  # the extent is exact
    # away from R1's corners (where +1 meets -1 on two sides) the mask is the rectangle pixel for pixel
    cy, cx = np.mgrid[0:frame_hw[0], 0:frame_hw[1]] + 0.5
    near_corner = np.zeros(frame_hw, bool)
    for qx in r1[:2]:
        for qy in r1[2:]:
            near_corner |= (np.abs(cx - qx) < 8) & (np.abs(cy - qy) < 8)
    assert not (mask ^ want)[~near_corner].any()
    assert (mask ^ want).sum() < 0.01 * want.sum()
    # nothing of R2-R5, outside the box: the crop is in the right place on both axes
    for other in ("R2", "R3", "R4", "R5"):
        assert not (mask & _centres_in(_frame_rect(rects[other], frame_hw), frame_hw)).any()


def test_the_box_comes_back_to_the_frame_through_the_letterbox(painted_models):
    from estimator.yolov8 import decode_yolov8_seg

    path, _ = painted_models["quarter"]
    seg = YoloV8Segmenter(path)
    for frame_hw, want in (((720, 1280), [400, 216, 880, 456]), ((768, 1024), [272, 240, 752, 480])):
        # box x 200-440, y 120-240 in the input; minus the padding, times 2
        x, lb = letterbox(np.zeros((*frame_hw, 3), np.uint8), PAINT_HW)
        res = dict(zip([o.name for o in seg.session.get_outputs()], seg.session.run(None, {seg.input_name: x})))
        (box, score, mask), = decode_yolov8_seg(res["output0"], res["output1"], lb)
        assert box == pytest.approx(want, abs=1e-4) and mask.shape == frame_hw


def test_nms_keeps_a_box_whose_overlap_is_exactly_the_threshold_and_handles_sub_pixel_boxes():
    """Greedy NMS by hand: B overlaps A by IoU 50 / 150 = 1/3 exactly (kept at iou 1/3, dropped below);
    boxes half a pixel wide or smaller are measured as they are (no pixel floor on widths, heights or
    unions); equal scores keep their input order; no boxes, no indices (an integer array)."""
    a, b = [0.0, 0.0, 10.0, 10.0], [0.0, 5.0, 10.0, 15.0]
    assert nms(np.array([a, b]), np.array([0.9, 0.8]), 1 / 3).tolist() == [0, 1]
    assert nms(np.array([a, b]), np.array([0.9, 0.8]), 0.33).tolist() == [0]
    assert nms(np.array([b, a]), np.array([0.8, 0.9]), 0.33).tolist() == [1]  # best first
    thin = np.array([[0.0, 0.0, 0.5, 10.0], [0.0, 5.0, 0.5, 15.0]])  # IoU 2.5 / 7.5 = 1/3
    assert nms(thin, np.array([0.9, 0.8]), 0.3).tolist() == [0]
    flat = np.array([[0.0, 0.0, 10.0, 0.5], [5.0, 0.0, 15.0, 0.5]])
    assert nms(flat, np.array([0.9, 0.8]), 0.3).tolist() == [0]
    tiny = np.array([[0.0, 0.0, 0.5, 0.5], [0.0, 0.0, 0.5, 0.5]])  # the same box: IoU 1, union 0.25 px^2
    assert nms(tiny, np.array([0.9, 0.8]), 0.5).tolist() == [0]
    apart = np.array([[20.0 * i, 0.0, 20.0 * i + 10.0, 10.0] for i in range(40)])  # disjoint
    tied = np.r_[np.full(20, 0.5), np.full(20, 0.7)]  # two groups of equal scores
    assert nms(apart, tied, 0.5).tolist() == list(range(20, 40)) + list(range(20))
    beside = np.array([[0.0, 0.0, 10.0, 10.0], [20.0, 0.0, 30.0, 10.0]])  # apart: no overlap at all
    assert nms(beside, np.array([0.9, 0.8]), 0.01).tolist() == [0, 1]
    assert nms(beside[:, [1, 0, 3, 2]], np.array([0.9, 0.8]), 0.01).tolist() == [0, 1]  # apart vertically
    none = nms(np.zeros((0, 4)), np.zeros(0), 0.5)
    assert none.shape == (0,) and none.dtype.kind == "i"


def test_the_decoder_takes_one_class_models_and_refuses_a_class_it_does_not_have():
    pred, protos = _outputs()
    lb = letterbox(np.zeros((720, 1280, 3), np.uint8), IN_HW)[1]
    one = np.delete(pred, 5, axis=1)  # one class left: 4 + 1 + 32 rows
    assert len(decode_yolov8_seg(one, protos, lb)) == 4
    for k, nc in ((1, 1), (2, 2), (-1, 2)):
        with pytest.raises(ValueError, match=f"^class {k}: the model has {nc} classes$"):
            decode_yolov8_seg(one if nc == 1 else pred, protos, lb, class_index=k)


def test_the_decoders_defaults_suppress_at_iou_0_7_and_keep_300():
    """Two class-0 boxes of IoU 0.78 are one instance by default (0.7), two at iou 0.8; of 310 disjoint
    candidates 300 come back, best first."""
    rng = np.random.default_rng(3)
    lb = letterbox(np.zeros((320, 320, 3), np.uint8), IN_HW)[1]
    protos = np.zeros((1, NM, 80, 80), np.float32)

    def outputs(boxes_cxcywh, scores):
        pred = np.zeros((1, 4 + NC + NM, len(scores)), np.float32)
        pred[0, :4] = np.asarray(boxes_cxcywh, np.float32).T
        pred[0, 4] = scores
        return pred

    # two 40 x 40 boxes, the second 5 px lower: overlap 40 x 35, IoU 1400 / 1800 = 0.78
    pair = outputs([[100, 100, 40, 40], [100, 105, 40, 40]], [0.9, 0.8])
    assert len(decode_yolov8_seg(pair, protos, lb)) == 1
    assert len(decode_yolov8_seg(pair, protos, lb, iou=0.8)) == 2
    grid = [[2 + 1.0 * (i % 20) * 16, 2 + 1.0 * (i // 20) * 16, 2, 2] for i in range(310)]  # 2 px boxes, apart
    scores = rng.uniform(0.3, 1.0, 310).astype(np.float32)
    found = decode_yolov8_seg(outputs(grid, scores), protos, lb)
    assert len(found) == 300
    assert [s for _, s, _ in found] == pytest.approx(sorted(scores, reverse=True)[:300])


@pytest.mark.parametrize("frame_hw, pads", [((716, 1280), ("top", 70, "bottom", 71)), ((1280, 716), ("left", 70, "right", 71))])
def test_an_odd_letterbox_margin_puts_the_extra_pixel_after_the_image(frame_hw, pads):
    """Ultralytics' rounding: a margin of 70.5 px is 70 before the image and 71 after it."""
    frame = np.full((*frame_hw, 3), 200, np.uint8)
    x, lb = letterbox(frame, IN_HW)
    grey, img = 114 / 255, 200 / 255
    rows = x[0, 0, :, 160] if pads[0] == "top" else x[0, 0, 160, :]
    assert (lb.pad_y if pads[0] == "top" else lb.pad_x) == 70
    assert rows[:70] == pytest.approx(grey) and rows[70] == pytest.approx(img)
    assert rows[-71:] == pytest.approx(grey) and rows[-72] == pytest.approx(img)


def _with_names(src, dst, names):
    m = onnx.load(str(src))
    del m.metadata_props[:]
    if names is not None:
        entry = m.metadata_props.add()
        entry.key, entry.value = "names", names
    onnx.save(m, str(dst))
    return dst


def test_classes_by_name_or_index_and_models_that_name_none(model_path, tmp_path):
    from calib.errors import InputError

    seg = YoloV8Segmenter(model_path)
    assert seg.names == {0: "window_band", 1: "door"} and seg.class_index == 0
    assert seg.session.get_session_options().intra_op_num_threads == 2  # the default
    assert YoloV8Segmenter(model_path, class_=1).class_index == 1
    assert YoloV8Segmenter(model_path, class_="1").class_index == 1  # an index written as text
    assert YoloV8Segmenter(model_path, class_="door").class_index == 1
    with pytest.raises(InputError, match=r"best\.onnx: no class named 'roof' \(the model has \['door', 'window_band'\]\)$"):
        YoloV8Segmenter(model_path, class_="roof")
    for names in (None, "['window_band', 'door']", "not python"):  # none, a list, garbage: no names
        assert YoloV8Segmenter(_with_names(model_path, tmp_path / "m.onnx", names)).names == {}
    with pytest.raises(InputError, match=r"nothere\.onnx: no such ONNX model$"):
        YoloV8Segmenter(tmp_path / "nothere.onnx")


class _OneOutput(torch.nn.Module):
    def forward(self, x):
        return x.mean(dim=(2, 3))


@pytest.mark.parametrize("dynamic", [{2: "h"}, {3: "w"}, {2: "h", 3: "w"}])
def test_a_model_without_a_fixed_input_size_or_without_prototypes_is_refused(model_path, tmp_path, dynamic):
    from calib.errors import InputError

    path = tmp_path / "dyn.onnx"
    torch.onnx.export(FakeYoloSeg(), torch.zeros(1, 3, *IN_HW), str(path), input_names=["images"],
                      output_names=["output1", "output0"], dynamo=False, opset_version=17,
                      dynamic_axes={"images": dynamic})
    with pytest.raises(InputError, match=r"dyn\.onnx: input images has shape \[.*\]; need 1x3xHxW with a fixed H and W$"):
        YoloV8Segmenter(path)
    one = tmp_path / "one.onnx"
    torch.onnx.export(_OneOutput(), torch.zeros(1, 3, *IN_HW), str(one), input_names=["images"], dynamo=False,
                      opset_version=17)
    with pytest.raises(InputError, match=r"one\.onnx: outputs \{.*\} are not a YOLOv8-seg export's \(one of rank 3: "
                                         r"boxes, one of rank 4: mask prototypes\)$"):
        YoloV8Segmenter(one)


def test_the_edge_tolerance_is_a_prototype_pixel_in_frame_pixels_and_two_more(model_path):
    """Prototypes at a quarter of the input, the input 320 px for a 1280 px frame: a prototype pixel is 16 frame
    pixels; the edges of a mask are trusted to that and 2 px."""
    assert YoloV8Segmenter(model_path).edge_tolerance_px == pytest.approx(4 * 1280 / 320 + 2)


def test_the_mask_is_cropped_to_its_box_on_prototype_pixel_edges_and_the_box_to_the_frame():
    """Prototypes +1 everywhere, one candidate's box [40, 80) x [100, 140) input px: exactly prototype
    columns 10-19 and rows 25-34 (a quarter). Zero outside the crop, so a pixel is in the mask wherever
    either bilinear resize gives it any weight of the crop: input column u samples prototype column
    (u + 0.5) / 4 - 0.5, inside for u in 38..81; frame column U samples input column (U + 0.5) / 4 - 0.5,
    inside for U in 150..329; rows likewise 98..141 in the input, 28..71 once the 70 px padding is taken
    off, 110..289 in the frame. A crop a prototype pixel wider or narrower moves an edge by 16 frame px. A
    box running off the frame comes back clipped to it; a score exactly at the threshold is kept."""
    lb = letterbox(np.zeros((720, 1280, 3), np.uint8), IN_HW)[1]
    protos = np.ones((1, NM, 80, 80), np.float32)
    pred = np.zeros((1, 4 + NC + NM, 2), np.float32)
    pred[0, :4, 0] = [60, 120, 40, 40]  # cx, cy, w, h
    pred[0, :4, 1] = [300, 200, 60, 300]  # runs off the frame's right and the padding above and below
    pred[0, 4] = [0.9, 0.25]  # the second exactly at conf
    pred[0, 4 + NC] = 1.0  # one prototype, weight 1
    found = decode_yolov8_seg(pred, protos, lb)
    assert len(found) == 2
    box, score, mask = found[0]
    rows, cols = np.nonzero(mask)
    assert (cols.min(), cols.max(), rows.min(), rows.max()) == (150, 329, 110, 289)
    assert mask.sum() == (329 - 150 + 1) * (289 - 110 + 1)  # the whole rectangle
    np.testing.assert_allclose(box, [160, 120, 320, 280])
    assert found[1][1] == pytest.approx(0.25)
    np.testing.assert_allclose(found[1][0], [(270 - 0) * 4, 0, 1280, 720])
