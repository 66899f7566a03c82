"""Ultralytics YOLOv8-seg models, exported to ONNX, as a segmenter (``--segmenter yolov8:PATH.onnx``).

Users who trained YOLOv8-seg on their own footage (as the seed paper did)
export it with ``yolo export model=best.pt format=onnx`` and use it
unchanged; Ultralytics itself is not needed to run it. The export's layout:

- input ``1 x 3 x H x W``: RGB in 0-1, letterboxed (aspect kept, padded
  with grey 114 to H x W, the padding split evenly); H and W are read from
  the model (exports are often a static 640 x 640 whatever the training size);
- ``output0`` ``(1, 4 + nc + 32, N)``: per candidate the box (centre x,
  centre y, width, height in input pixels), the nc class scores (already
  through a sigmoid) and 32 mask coefficients;
- ``output1`` ``(1, 32, H/4, W/4)``: the mask prototypes.

The two outputs are told apart by their rank, not their order. Decoding as
Ultralytics does: candidates whose chosen class scores at least ``conf``,
class-aware non-maximum suppression at IoU ``iou`` (defaults 0.25 and 0.7),
mask = sigmoid(coefficients x prototypes) > 0.5, the logits cropped to the box
(zero outside), upsampled (bilinear) to the input and un-letterboxed to the
frame before the threshold.
"""

from __future__ import annotations

import ast
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from calib.errors import InputError
from estimator.onnx_session import WORKER_THREADS, open_session
from estimator.segment import Instance, instance_from_mask

__all__ = ["Letterbox", "YoloV8Segmenter", "decode_yolov8_seg", "letterbox", "nms"]

PAD_VALUE = 114


@dataclass(frozen=True)
class Letterbox:
    """How a frame was fitted into the model's input: scale, then padding (left, top) in input pixels."""

    scale: float
    pad_x: int
    pad_y: int
    input_hw: tuple[int, int]
    frame_hw: tuple[int, int]


def letterbox(image_bgr: np.ndarray, input_hw: tuple[int, int]) -> tuple[np.ndarray, Letterbox]:
    """The model input (1, 3, H, W) float32 RGB in 0-1, and the letterbox used (Ultralytics' rounding)."""
    h, w = image_bgr.shape[:2]
    H, W = input_hw
    r = min(H / h, W / w)
    nw, nh = int(round(w * r)), int(round(h * r))
    dw, dh = (W - nw) / 2, (H - nh) / 2
    left, top = int(round(dw - 0.1)), int(round(dh - 0.1))
    right, bottom = int(round(dw + 0.1)), int(round(dh + 0.1))
    img = image_bgr if (nw, nh) == (w, h) else cv2.resize(image_bgr, (nw, nh), interpolation=cv2.INTER_LINEAR)
    img = cv2.copyMakeBorder(img, top, bottom, left, right, cv2.BORDER_CONSTANT, value=(PAD_VALUE,) * 3)
    x = cv2.cvtColor(img, cv2.COLOR_BGR2RGB).astype(np.float32).transpose(2, 0, 1)[None] / 255.0
    return np.ascontiguousarray(x), Letterbox(r, left, top, (H, W), (h, w))


def nms(boxes_xyxy: np.ndarray, scores: np.ndarray, iou: float) -> np.ndarray:
    """Indices kept by greedy non-maximum suppression, best first."""
    order = np.argsort(-scores, kind="stable")
    keep = []
    x0, y0, x1, y1 = boxes_xyxy.T
    area = np.maximum(x1 - x0, 0) * np.maximum(y1 - y0, 0)
    while len(order):
        i = order[0]
        keep.append(i)
        rest = order[1:]
        w = np.maximum(np.minimum(x1[i], x1[rest]) - np.maximum(x0[i], x0[rest]), 0)
        h = np.maximum(np.minimum(y1[i], y1[rest]) - np.maximum(y0[i], y0[rest]), 0)
        inter = w * h
        order = rest[inter / np.maximum(area[i] + area[rest] - inter, 1e-12) <= iou]
    return np.array(keep, dtype=np.int64)


def decode_yolov8_seg(out0: np.ndarray, out1: np.ndarray, lb: Letterbox, *, conf: float = 0.25, iou: float = 0.7,
                      class_index: int = 0, max_det: int = 300):
    """Instances of one class from a YOLOv8-seg export's two outputs.

    Returns ``[(box_xyxy (4,) in frame pixels, score, mask (frame H, W) bool), ...]``, best first.
    """
    pred = out0[0]  # (4 + nc + 32, N)
    protos = out1[0]  # (32, mh, mw)
    nm = protos.shape[0]
    nc = pred.shape[0] - 4 - nm
    if nc < 1 or not 0 <= class_index < nc:
        raise ValueError(f"class {class_index}: the model has {nc} classes")
    scores_all = pred[4:4 + nc]  # (nc, N)
    best = np.argmax(scores_all, axis=0)
    score = scores_all[best, np.arange(pred.shape[1])]
    # a candidate is the class its best score names (as Ultralytics keeps one class per box)
    sel = np.flatnonzero((best == class_index) & (score >= conf))
    if not len(sel):
        return []
    cx, cy, bw, bh = pred[:4, sel]
    boxes = np.stack([cx - bw / 2, cy - bh / 2, cx + bw / 2, cy + bh / 2], -1)
    keep = nms(boxes, score[sel], iou)[:max_det]  # one class: class-aware is plain NMS
    H, W = lb.input_hw
    mh, mw = protos.shape[1:]
    fh, fw = lb.frame_hw
    yy, xx = np.mgrid[0:mh, 0:mw]
    sx, sy = mw / W, mh / H
    out = []
    for j in keep:
        b = boxes[j]
        coef = pred[4 + nc:, sel[j]]
        logit = np.tensordot(coef, protos, axes=1)  # (mh, mw)
        # crop to the box in prototype pixels, then up to the input (bilinear) and back to the frame
        inside = (xx >= b[0] * sx) & (xx < b[2] * sx) & (yy >= b[1] * sy) & (yy < b[3] * sy)
        logit = np.where(inside, logit, 0.0).astype(np.float32)  # Ultralytics' crop_mask: zero outside
        up = cv2.resize(logit, (W, H), interpolation=cv2.INTER_LINEAR)
        x0, y0 = lb.pad_x, lb.pad_y
        nw, nh = int(round(fw * lb.scale)), int(round(fh * lb.scale))
        frame_logit = cv2.resize(up[y0:y0 + nh, x0:x0 + nw], (fw, fh), interpolation=cv2.INTER_LINEAR)
        box_frame = (b - [x0, y0, x0, y0]) / lb.scale
        # sigmoid > 0.5, i.e. logit > 0
        out.append((np.clip(box_frame, 0, [fw, fh, fw, fh]), float(score[sel[j]]), frame_logit > 0.0))
    return out


def _class_names(session) -> dict[int, str]:
    meta = session.get_modelmeta().custom_metadata_map or {}
    try:
        names = ast.literal_eval(meta.get("names", "{}"))
    except (ValueError, SyntaxError):
        return {}
    return {int(k): str(v) for k, v in names.items()} if isinstance(names, dict) else {}


class YoloV8Segmenter:
    """A YOLOv8-seg ONNX export as a ``Segmenter`` (see the module docstring).

    ``class_`` picks the window-band class by name or index (default: index 0).
    """

    name = "yolov8"

    def __init__(self, path, *, conf: float = 0.25, iou: float = 0.7, class_: str | int | None = None,
                 threads: int = 2) -> None:
        self.path = Path(path)
        if not self.path.is_file():
            raise InputError(f"{self.path}: no such ONNX model")
        self.session = open_session(self.path, threads)
        inp = self.session.get_inputs()[0]
        shape = inp.shape
        if len(shape) != 4 or not all(isinstance(d, int) for d in shape[2:]):
            raise InputError(f"{self.path}: input {inp.name} has shape {shape}; need 1x3xHxW with a fixed H and W")
        self.input_name = inp.name
        self.input_hw = (int(shape[2]), int(shape[3]))
        outs = self.session.get_outputs()
        ranks = {o.name: len(o.shape) for o in outs}
        try:
            self.out_pred = next(n for n, r in ranks.items() if r == 3)
            self.out_proto = next(n for n, r in ranks.items() if r == 4)
        except StopIteration:
            raise InputError(f"{self.path}: outputs {ranks} are not a YOLOv8-seg export's "
                             "(one of rank 3: boxes, one of rank 4: mask prototypes)") from None
        self.names = _class_names(self.session)
        self.class_index = self._class_index(class_)
        self.conf, self.iou = conf, iou
        # masks from prototypes at a quarter of the input resolution, the input a fraction of the frame
        self.edge_tolerance_px = 4 * 1280 / max(self.input_hw) + 2

    def _class_index(self, class_) -> int:
        if class_ is None:
            return 0
        if isinstance(class_, int) or str(class_).isdigit():
            return int(class_)
        for k, v in self.names.items():
            if v == class_:
                return k
        raise InputError(f"{self.path}: no class named {class_!r} (the model has {sorted(self.names.values())})")

    def __reduce__(self):  # worker processes rebuild the session from the file, on their share of the cores
        return (_rebuild, (str(self.path), self.conf, self.iou, self.class_index, WORKER_THREADS))

    def segment(self, image_bgr: np.ndarray) -> list[Instance]:
        x, lb = letterbox(image_bgr, self.input_hw)
        res = dict(zip([o.name for o in self.session.get_outputs()], self.session.run(None, {self.input_name: x})))
        found = decode_yolov8_seg(res[self.out_pred], res[self.out_proto], lb, conf=self.conf, iou=self.iou,
                                  class_index=self.class_index)
        return [inst for _, score, mask in found if (inst := instance_from_mask(mask, (0, 0), score)) is not None]


def _rebuild(path, conf, iou, class_index, threads):
    return YoloV8Segmenter(path, conf=conf, iou=iou, class_=class_index, threads=threads)

