"""Our trained BandNet as a segmenter (``--segmenter model:MODEL_DIR``), run by onnxruntime.

MODEL_DIR holds ``model.onnx`` and ``model.json`` (the model card:
input size, thresholds, data, training). A frame is resized to the model's
input (16:9 frames fill it; no letterbox) less a margin that mirrors the
frame's edges (``INFERENCE_MARGIN_PX``: the network sees bands run on past
the frame's border, where zero padding alone made it miss band pixels near
it), the network gives band and outline
probabilities at half the input resolution (the outline: what separates one
car's band from the next where they nearly touch); instances are the
connected parts of band-and-not-outline, each grown back over the outline it
lost (as far as the training targets drew it), mapped to the frame and kept
when large enough. Each instance's outline is then snapped to the image
(``snap_to_image``): the network's map is several frame pixels coarse, the
band's lit pixels are not. The geometry downstream refines the edges on the
image itself; the network has to point it at the right band, one per car.
"""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np

from calib.errors import InputError
from estimator.onnx_session import WORKER_THREADS, open_session
from estimator.edges import SATURATED
from estimator.segment import Instance, brightest_channel, dark_band, instance_from_mask, instance_from_polygon, pixel_hull, second_look

__all__ = ["MODEL_CARD", "MODEL_FILE", "SHIPPED_MODEL_DIR", "ModelSegmenter", "instances_from_maps", "preprocess",
           "snap_to_image"]

MODEL_FILE = "model.onnx"
SHIPPED_MODEL_DIR = Path(__file__).parent / "models" / "bandnet"  # what `--segmenter auto` uses when present
MODEL_CARD = "model.json"
MIN_AREA_OUT_PX = 6  # at the output resolution: smaller parts are noise
OUTLINE_REACH_OUT_PX = 2  # how far the outline reaches into a band (estimator.train.SEPARATOR_REACH)
SNAPPED_TOLERANCE_PX = 3  # px: the edge search around a snapped outline
FRAME_HW_NOMINAL = (720, 1280)  # the frames the tolerance is reckoned for
#: Input pixels (left and right, top and bottom) of mirrored frame around the frame at inference:
#: measured on the held-out frames, band recall within 16 px of the left and right borders
#: rises from 0.66 to 0.77 (0.96 inside), for 16 % more input pixels.
INFERENCE_MARGIN_PX = (24, 8)


def downscale(image: np.ndarray, size_wh: tuple[int, int]) -> np.ndarray:
    """The image resized to ``size_wh`` for the network: halved by pixel areas while that stays above it, then bilinear.

    OpenCV's area resize is fast at whole ratios only (a 1280x720 frame to
    480x272 takes 5 ms on one core, halving and bilinear 1 ms); on the held-out
    frames the network's scores are the same either way.
    """
    W, H = size_wh
    while image.shape[1] >= 2 * W and image.shape[0] >= 2 * H:
        image = cv2.resize(image, ((image.shape[1] + 1) // 2, (image.shape[0] + 1) // 2), interpolation=cv2.INTER_AREA)
    if image.shape[:2] == (H, W):
        return image
    return cv2.resize(image, (W, H), interpolation=cv2.INTER_LINEAR if image.shape[1] < 2 * W else cv2.INTER_AREA)


def preprocess(image_bgr: np.ndarray, input_hw: tuple[int, int], margin_px: tuple[int, int] = (0, 0)) -> np.ndarray:
    """(1, 3, H, W) float32 RGB in 0-1 at the model's input size (H, W), the frame inside a mirrored margin.

    ``margin_px`` = (left and right, top and bottom) input pixels of the frame mirrored at its edges.
    """
    H, W = input_hw
    p, q = margin_px
    return _tensor(downscale(image_bgr, (W - 2 * p, H - 2 * q)), margin_px)


def _tensor(small_bgr: np.ndarray, margin_px: tuple[int, int]) -> np.ndarray:
    """``preprocess`` of a frame already shrunk to the input's inner size."""
    p, q = margin_px
    img = cv2.copyMakeBorder(small_bgr, q, q, p, p, cv2.BORDER_REFLECT_101) if p or q else small_bgr
    return np.ascontiguousarray(cv2.cvtColor(img, cv2.COLOR_BGR2RGB).transpose(2, 0, 1)[None], dtype=np.float32) / 255.0


def snap_to_image(inst: Instance, image_bgr: np.ndarray, grow_px: int) -> Instance:
    """The instance's outline snapped to the image: the hull of its lit pixels.

    Lit: above Otsu's level among the pixels of the mask grown by ``grow_px``
    (the network's pixel size in the frame), and not saturated (a headlight
    beside the band is not the band); below it where the band is darker
    than its surroundings (``dark_band``: windows by day). The instance is kept as it is when
    too few lit pixels are found (a band too dim to threshold).
    """
    H, W = image_bgr.shape[:2]
    u0, v0, u1, v1 = inst.box
    U0, V0, U1, V1 = max(u0 - grow_px, 0), max(v0 - grow_px, 0), min(u1 + grow_px, W), min(v1 + grow_px, H)
    crop = image_bgr[V0:V1, U0:U1]
    roi = cv2.cvtColor(crop, cv2.COLOR_BGR2GRAY) if crop.ndim == 3 else crop
    region = np.zeros((V1 - V0, U1 - U0), np.uint8)
    region[v0 - V0:v1 - V0, u0 - U0:u1 - U0] = inst.mask
    region = cv2.dilate(region, np.ones((2 * grow_px + 1,) * 2, np.uint8)) > 0
    vals = roi[region]
    if vals.size < 16 or int(vals.max()) - int(vals.min()) < 16:
        return inst
    t, _ = cv2.threshold(vals.reshape(1, -1), 0, 255, cv2.THRESH_BINARY | cv2.THRESH_OTSU)
    inner = np.zeros_like(region)
    inner[v0 - V0:v1 - V0, u0 - U0:u1 - U0] = inst.mask
    if dark_band(roi, inner.astype(bool)):  # by day: the band's pixels are the dark ones
        lit = region & (roi < t)
    else:
        lit = region & (roi > t) & (brightest_channel(crop) < SATURATED)
    if np.count_nonzero(lit) < 0.3 * np.count_nonzero(inst.mask):
        return inst
    hull = pixel_hull(lit, (U0, V0))
    return instance_from_polygon(hull, (H, W), inst.score) or inst


def _sigmoid(x: np.ndarray) -> np.ndarray:
    return 0.5 * (1.0 + np.tanh(0.5 * x))  # no overflow for large logits


def instances_from_maps(band_p: np.ndarray, outline_p: np.ndarray, frame_hw: tuple[int, int], *,
                        threshold: float = 0.5) -> list[Instance]:
    """Instances from band and outline probability maps (output resolution) mapped to the frame."""
    fh, fw = frame_hw
    oh, ow = band_p.shape
    band = band_p > threshold
    core = (band & (outline_p <= threshold)).astype(np.uint8)
    n, labels, stats, _ = cv2.connectedComponentsWithStats(core, connectivity=4)
    sx, sy = fw / ow, fh / oh
    out = []
    grow = cv2.getStructuringElement(cv2.MORPH_RECT, (2 * OUTLINE_REACH_OUT_PX + 1,) * 2)
    for k in range(1, n):
        x, y, w, h, area = (int(v) for v in stats[k])
        if area < MIN_AREA_OUT_PX:
            continue
        x0, y0, x1, y1 = max(x - 2, 0), max(y - 2, 0), min(x + w + 2, ow), min(y + h + 2, oh)
        part = (labels[y0:y1, x0:x1] == k).astype(np.uint8)
        free = band[y0:y1, x0:x1] & np.isin(labels[y0:y1, x0:x1], (0, k))  # not another part's core
        part = cv2.dilate(part, grow) & free  # the outline pixels it lost
        prob = band_p[y0:y1, x0:x1] * part
        score = float(prob[part > 0].mean())
        # to frame pixels: the box, then the part upsampled (bilinear) and thresholded
        u0, v0 = int(np.floor(x0 * sx)), int(np.floor(y0 * sy))
        u1, v1 = min(int(np.ceil(x1 * sx)), fw), min(int(np.ceil(y1 * sy)), fh)
        up = cv2.resize(part.astype(np.float32), (u1 - u0, v1 - v0), interpolation=cv2.INTER_LINEAR) > 0.5
        inst = instance_from_mask(up, (u0, v0), score)
        if inst is not None:
            out.append(inst)
    return out


class ModelSegmenter:
    """A trained BandNet (``estimate train``'s output directory) as a ``Segmenter``."""

    name = "model"

    def __init__(self, model_dir, *, threads: int = 2, snap: bool = True, second: bool = True) -> None:
        self.dir = Path(model_dir)
        path = self.dir / MODEL_FILE
        card = self.dir / MODEL_CARD
        if not path.is_file():
            raise InputError(f"{path}: no such model (train one with `estimate train`)")
        try:
            self.card = json.loads(card.read_text()) if card.is_file() else {}
        except json.JSONDecodeError as exc:
            raise InputError(f"{card}: not JSON ({exc.msg})") from None
        self.session = open_session(path, threads)
        shape = self.session.get_inputs()[0].shape
        if len(shape) != 4 or not all(isinstance(d, int) for d in shape[2:]):
            raise InputError(f"{path}: input shape {shape}: need 1x3xHxW with a fixed H and W")
        self.input_name = self.session.get_inputs()[0].name
        self.input_hw = (int(shape[2]), int(shape[3]))  # the network's input, margins included
        self.margin_px = tuple(int(m) for m in self.card.get("margin_px", (0, 0)))
        if len(self.margin_px) != 2 or any(m < 0 or m % 2 for m in self.margin_px) \
                or 2 * self.margin_px[1] >= self.input_hw[0] or 2 * self.margin_px[0] >= self.input_hw[1]:
            raise InputError(f"{card}: margin_px: need two even margins (input pixels) that fit {self.input_hw}")
        self.inner_hw = (self.input_hw[0] - 2 * self.margin_px[1], self.input_hw[1] - 2 * self.margin_px[0])
        self.threshold = float(self.card.get("threshold", 0.5))
        # the lights it is shown to handle (the card's, set where a benchmark showed them; none unless said)
        self.conditions = tuple(self.card.get("conditions", ()))
        self.snap = snap  # outlines snapped to the image's lit pixels (snap_to_image)
        self.second = second  # small bands the network misses, by the classical rules (segment.second_look)
        # unsnapped masks come from a map at half the input resolution: their edges are this coarse in
        # the frame; snapped ones are as the lit pixels, and a wide search there finds glare halos
        self.edge_tolerance_px = SNAPPED_TOLERANCE_PX if snap else 2 * max(FRAME_HW_NOMINAL[0] / self.inner_hw[0], 1.0) + 2

    def __reduce__(self):  # worker processes reload the model from its directory, on their share of the cores
        return (_load, (str(self.dir), WORKER_THREADS, self.snap, self.second))

    def input_tensor(self, image_bgr: np.ndarray) -> np.ndarray:
        """The network's input for a frame."""
        return preprocess(image_bgr, self.input_hw, self.margin_px)

    def shrunk(self, image_bgr: np.ndarray) -> np.ndarray:
        """The frame at the network's input size, margins not included (BGR uint8)."""
        return downscale(image_bgr, (self.inner_hw[1], self.inner_hw[0]))

    def maps(self, image_bgr: np.ndarray, shrunk: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Band and outline probabilities over the frame (output resolution: half the input's; margins cut off).

        ``shrunk``: the frame already at the input size (``shrunk()``), when the caller has it.
        """
        small = self.shrunk(image_bgr) if shrunk is None else shrunk
        y = self.session.run(None, {self.input_name: _tensor(small, self.margin_px)})[0][0]
        p, q = self.margin_px[0] // 2, self.margin_px[1] // 2
        y = y[:, q:q + (self.inner_hw[0] + 1) // 2, p:p + (self.inner_hw[1] + 1) // 2]
        return _sigmoid(y[0]), _sigmoid(y[1])

    def segment(self, image_bgr: np.ndarray) -> list[Instance]:
        small = self.shrunk(image_bgr)
        band, outline = self.maps(image_bgr, small)
        found = instances_from_maps(band, outline, image_bgr.shape[:2], threshold=self.threshold)
        if self.snap:
            grow = int(np.ceil(max(image_bgr.shape[0] / band.shape[0], image_bgr.shape[1] / band.shape[1])))
            found = [snap_to_image(i, image_bgr, grow) for i in found]
        return found + second_look(image_bgr, found, shrunk=small) if self.second else found


def _load(model_dir: str, threads: int, snap: bool, second: bool = True) -> ModelSegmenter:
    return ModelSegmenter(model_dir, threads=threads, snap=snap, second=second)
