"""Segmenters: a frame in, one instance per visible car's window band out.

The interface every segmenter obeys (``Segmenter.segment``): a BGR uint8 frame
-> a list of ``Instance`` (the band's mask inside its bounding box, its polygon,
a score). The geometry downstream only uses the mask to know where to look.

``ClassicalSegmenter``: lit windows are bright blobs on a dark tunnel. Blobs
are thresholded, filtered (saturated blobs are lamps or headlights, not
windows; tiny or ragged ones are noise), and chained into bands: a car's
windows sit side by side with overlapping rows and similar heights, with gaps
between them narrower than the windows; the gap to the next car is several
window widths long, so a chain is cut there (one instance per car). A lone
blob is kept when it is window-like (tall enough, filled, unclipped): the
only window of a car in view, or a far car whose windows merged into one blob.
Lamps, headlights and tail lights are rejected as saturated (in their
brightest channel).

``second_look``: the same rules, on the small lit blobs that no instance of
another segmenter covers (a network misses a far car seen along its side,
one lit parallelogram a few pixels wide, taking it for a lamp). Looked for on
the frame as the network was given it, checked at full resolution; the
geometry asks more of what it finds (``Instance.second_look``).
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, replace
from typing import Protocol

import cv2
import numpy as np

__all__ = ["SEGMENTERS", "ClassicalSegmenter", "brightest_channel", "dark_band", "instance_from_mask", "Instance", "Segmenter", "make_segmenter", "merge_instances",
           "rasterize", "second_look", "split_instance"]


@dataclass
class Instance:
    """One band.

    Attributes
    ----------
    box : (u0, v0, u1, v1) int
        Bounding box, end-exclusive, in frame pixels.
    mask : (v1 - v0, u1 - u0) bool
        The band inside ``box``.
    polygon_px : (N, 2) float
        Outline in frame pixels.
    score : float
        Confidence in [0, 1].
    windows : int or None
        Windows the segmenter counted (None if it does not count them).
    second_look : bool
        Found by ``second_look`` where the segmenter saw nothing: the geometry
        asks more of it (its windows at the stock's height above the rail).
    """

    box: tuple[int, int, int, int]
    mask: np.ndarray
    polygon_px: np.ndarray
    score: float
    windows: int | None = None
    second_look: bool = False


class Segmenter(Protocol):
    """Frames to band instances. A segmenter whose masks are coarse says how coarse in an optional
    ``edge_tolerance_px`` (frame pixels; the edge search then looks that far). ``conditions``: the
    frames' lights it is shown to handle (``estimator.conditions.CONDITIONS``; a zone is cleared only
    in those; a segmenter that does not say is shown to handle none)."""

    name: str

    def segment(self, image_bgr: np.ndarray) -> list[Instance]: ...


def brightest_channel(image: np.ndarray) -> np.ndarray:
    """Per pixel, the brightest of the BGR channels (the image itself when grey).

    ``np.maximum`` on the three planes: a reduction along the last axis
    (``max(axis=2)``) is several times slower on uint8 images.
    """
    if image.ndim == 2:
        return image
    return np.maximum(np.maximum(image[..., 0], image[..., 1]), image[..., 2])


DARK_RING_PX = 4  # the ring around a band that ``dark_band`` compares it with


def dark_band(image: np.ndarray, inside: np.ndarray) -> bool:
    """Whether a band is darker than what surrounds it: windows by day, darker than a sunlit body.

    ``image``: one channel (8-bit or linear); ``inside``: the band's mask (bool, same shape). The band's
    mean against the mean of a ring ``DARK_RING_PX`` wide around it (the body above and below): a band
    is a share f of glass and 1 - f of body (between windows), so its mean lies below the body's exactly
    when its glass is darker than the body, whatever the share.
    """
    ring = cv2.dilate(inside.astype(np.uint8), np.ones((2 * DARK_RING_PX + 1,) * 2, np.uint8)).astype(bool) & ~inside
    a, b = image[inside], image[ring]
    return bool(a.size and b.size and float(a.mean()) < float(b.mean()))


def rasterize(polygon_px: np.ndarray, shape_hw: tuple[int, int]) -> np.ndarray:
    """Fill a polygon (N, 2) into a bool image of ``shape_hw``: the pixels whose centre it holds.

    Pixel-centre coordinates (pixel (row r, column c) is the point (c, r)),
    even-odd rule, a centre on a left or top boundary inside. As the truth
    masks (a pixel is the band's when over half of it is): OpenCV's
    ``fillPoly`` also takes every pixel the outline touches, half a pixel
    too much on each side, which a band a dozen pixels tall feels.
    """
    H, W = shape_hw
    m = np.zeros((H, W), bool)
    p = np.asarray(polygon_px, np.float64).reshape(-1, 2)
    if len(p) < 3 or not np.all(np.isfinite(p)):
        return m
    x0, y0 = p[:, 0], p[:, 1]
    x1, y1 = np.roll(x0, -1), np.roll(y0, -1)
    r0, r1 = max(int(np.ceil(y0.min())), 0), min(int(np.ceil(y0.max())) - 1, H - 1)
    if r1 < r0:
        return m
    rows = np.arange(r0, r1 + 1, dtype=np.float64)[:, None]
    lo, hi = np.minimum(y0, y1), np.maximum(y0, y1)
    cross = (rows >= lo) & (rows < hi)  # (R, E): half-open, so a vertex is crossed once
    with np.errstate(divide="ignore", invalid="ignore"):
        xs = np.where(cross, x0 + (rows - y0) * (x1 - x0) / (y1 - y0), np.inf)
    xs.sort(axis=1)
    k = int(cross.sum(axis=1).max()) // 2 * 2
    if k == 0:
        return m
    xs = xs[:, :k]
    # columns c with x_in <= c < x_out for each (in, out) pair of crossings: +1 / -1, then a running sum
    c = np.clip(np.ceil(xs), 0, W).astype(np.int64)
    c[~np.isfinite(xs)] = W
    diff = np.zeros((len(rows), W + 1), np.int32)
    r = np.broadcast_to(np.arange(len(rows))[:, None], c.shape)
    np.add.at(diff, (r[:, 0::2], c[:, 0::2]), 1)
    np.add.at(diff, (r[:, 1::2], c[:, 1::2]), -1)
    m[r0:r1 + 1] = np.cumsum(diff[:, :W], axis=1) > 0
    return m


def pixel_hull(mask: np.ndarray, origin: tuple[int, int] = (0, 0)) -> np.ndarray:
    """The convex hull (N, 2) of a bool mask's pixels (whole pixels, frame coordinates: ``origin`` its top-left)."""
    cols = np.flatnonzero(mask.any(axis=0))
    top = np.argmax(mask[:, cols], axis=0)
    bot = mask.shape[0] - 1 - np.argmax(mask[::-1, cols], axis=0)
    u, t, b = cols + origin[0], top + origin[1], bot + origin[1]
    # each column's top and bottom pixel by their outer corners: the hull covers whole pixels
    pts = np.stack([np.r_[u - 0.5, u + 0.5, u - 0.5, u + 0.5], np.r_[t - 0.5, t - 0.5, b + 0.5, b + 0.5]], -1)
    pts = pts.astype(np.float32)
    return cv2.convexHull(pts).reshape(-1, 2).astype(np.float64)


def instance_from_polygon(polygon_px: np.ndarray, shape_hw, score: float, windows: int | None = None) -> Instance | None:
    p = np.asarray(polygon_px, np.float64).reshape(-1, 2)
    H, W = shape_hw
    u0, v0 = (int(max(np.floor(p[:, i].min()), 0)) for i in (0, 1))
    u1, v1 = int(min(np.ceil(p[:, 0].max()) + 1, W)), int(min(np.ceil(p[:, 1].max()) + 1, H))
    if u1 <= u0 or v1 <= v0:
        return None
    mask = rasterize(p - [u0, v0], (v1 - v0, u1 - u0))
    if not mask.any():
        return None
    return Instance((u0, v0, u1, v1), mask, p, float(score), windows)


def instance_from_mask(mask: np.ndarray, origin: tuple[int, int], score: float,
                       windows: int | None = None) -> Instance | None:
    """An instance from a bool mask whose top-left pixel is at ``origin`` (u, v) in the frame (None if tiny)."""
    if np.count_nonzero(mask) < 3:
        return None
    rows, cols = np.flatnonzero(mask.any(axis=1)), np.flatnonzero(mask.any(axis=0))
    u0, v0 = int(cols[0]) + origin[0], int(rows[0]) + origin[1]
    u1, v1 = int(cols[-1]) + origin[0] + 1, int(rows[-1]) + origin[1] + 1
    sub = mask[v0 - origin[1]:v1 - origin[1], u0 - origin[0]:u1 - origin[0]]
    hull = pixel_hull(sub, (u0, v0))
    return Instance((u0, v0, u1, v1), sub.copy(), hull, float(score), windows)


def split_instance(inst: Instance, u_cut: int, shape_hw) -> tuple[Instance | None, Instance | None]:
    """The parts of an instance left of frame column ``u_cut`` and from it on."""
    u0, v0 = inst.box[:2]
    k = int(np.clip(u_cut - u0, 0, inst.mask.shape[1]))
    left, right = inst.mask.copy(), inst.mask.copy()
    left[:, k:] = False
    right[:, :k] = False
    parts = (instance_from_mask(left, (u0, v0), inst.score), instance_from_mask(right, (u0, v0), inst.score))
    return tuple(replace(p, second_look=inst.second_look) if p is not None else None for p in parts)


def merge_instances(a: Instance, b: Instance, shape_hw) -> Instance | None:
    """One instance covering both (the convex hull of their polygons)."""
    pts = np.concatenate([a.polygon_px, b.polygon_px]).astype(np.float32)
    hull = cv2.convexHull(pts).reshape(-1, 2).astype(np.float64)
    windows = a.windows + b.windows if a.windows is not None and b.windows is not None else None
    union = instance_from_polygon(hull, shape_hw, max(a.score, b.score), windows)
    # a second look's band joined to the segmenter's own is the segmenter's
    return replace(union, second_look=a.second_look and b.second_look) if union is not None else None


@dataclass(frozen=True)
class _Blob:
    label: int
    u0: int
    v0: int
    w: int
    h: int
    area: int

    @property
    def u1(self) -> int:
        return self.u0 + self.w

    @property
    def v1(self) -> int:
        return self.v0 + self.h


class ClassicalSegmenter:
    """Bright-window blobs chained into one band per car (see the module docstring).

    Parameters
    ----------
    threshold : int or None
        8-bit grey level for "lit"; None: Otsu's level on the frame, at least
        ``min_threshold``.
    min_height_px : int
        Blobs shorter than this are noise (a band at 150 m is about 15 px).
    """

    name = "classical"
    conditions = ("dark",)  # lit windows on a darker body: not daylight's dark windows on a bright one

    def __init__(self, *, threshold: int | None = None, min_threshold: int = 60, min_height_px: int = 6,
                 min_lone_height_px: int = 8, saturated: int = 250, max_saturated_fraction: float = 0.2) -> None:
        self.threshold = threshold
        self.min_threshold = min_threshold
        self.min_height_px = min_height_px
        self.saturated = saturated
        self.max_saturated_fraction = max_saturated_fraction
        self.min_lone_height_px = min_lone_height_px

    def level(self, gray: np.ndarray) -> int:
        """The 8-bit grey level above which a pixel is lit."""
        if self.threshold is not None:
            return self.threshold
        t, _ = cv2.threshold(gray, 0, 255, cv2.THRESH_BINARY | cv2.THRESH_OTSU)
        return max(int(t), self.min_threshold)

    def _blobs(self, gray: np.ndarray, brightest: np.ndarray):
        t = self.level(gray)
        binary = (gray > t).astype(np.uint8)
        n, labels, stats, _ = cv2.connectedComponentsWithStats(binary, connectivity=8)
        blobs = []
        for k in range(1, n):
            u0, v0, w, h, area = (int(x) for x in stats[k])
            if h < self.min_height_px or area < 0.4 * w * h or area < 8:
                continue
            blobs.append(_Blob(k, u0, v0, w, h, area))
        sat = []
        for b in blobs:
            roi = brightest_channel(brightest[b.v0:b.v1, b.u0:b.u1])
            own = labels[b.v0:b.v1, b.u0:b.u1] == b.label
            frac = float((roi[own] >= self.saturated).mean())
            sat.append(frac)
        blobs = [b for b, f in zip(blobs, sat) if f <= self.max_saturated_fraction]
        return blobs, labels

    @staticmethod
    def _neighbours(a: _Blob, b: _Blob, height: int) -> bool:
        """Could ``b`` (to the right of ``a``) be the next window of the same band?"""
        overlap = min(a.v1, b.v1) - max(a.v0, b.v0)
        if overlap < 0.6 * min(a.h, b.h):
            return False
        cut = min(a.v0, b.v0) <= 0 or max(a.v1, b.v1) >= height  # the image border shortens them
        if not cut and not 0.6 <= b.h / a.h <= 1 / 0.6:
            return False
        gap = b.u0 - a.u1
        return -0.5 * min(a.w, b.w) <= gap <= 1.5 * max(a.h, b.h)

    @staticmethod
    def _split(chain: list[_Blob]) -> list[list[_Blob]]:
        """Cut a chain at the gap to the next car.

        Within a car, gaps are narrower than the windows and alike from one to
        the next (perspective changes them slowly); the gap between two cars
        is several window widths long, or, where a far car's windows merge
        into few blobs, still several times the neighbouring gaps.
        """
        gaps = [b.u0 - a.u1 for a, b in zip(chain, chain[1:])]
        out, cur = [], [chain[0]]
        for i, (a, b) in enumerate(zip(chain, chain[1:])):
            g = gaps[i]
            near = [gaps[j] for j in range(max(0, i - 2), min(len(gaps), i + 3)) if j != i]
            local = float(np.median(near)) if near else None
            # a far car's windows merge into wide blobs: then only the gap to the next car shows
            merged = g >= 2 and min(a.w, b.w) > 4.0 * g
            if merged or (g > 4 and (g > 2.0 * max(a.w, b.w) or (local is not None and g > 3.0 * max(local, 1.0)))):
                out.append(cur)
                cur = [b]
            else:
                cur.append(b)
        out.append(cur)
        return out

    def _chains(self, blobs: list[_Blob], height: int) -> list[list[_Blob]]:
        blobs = sorted(blobs, key=lambda b: b.u0)
        used = [False] * len(blobs)
        chains = []
        for i, b in enumerate(blobs):
            if used[i]:
                continue
            chain, used[i] = [b], True
            while True:
                last = chain[-1]
                best, best_gap = None, None
                for j in range(len(blobs)):
                    if used[j] or blobs[j].u0 < last.u0 or not self._neighbours(last, blobs[j], height):
                        continue
                    gap = blobs[j].u0 - last.u1
                    if best is None or gap < best_gap:
                        best, best_gap = j, gap
                if best is None:
                    break
                used[best] = True
                chain.append(blobs[best])
            chains += self._split(chain)
        return chains

    def segment(self, image_bgr: np.ndarray) -> list[Instance]:
        if image_bgr.ndim == 2:
            gray = brightest = image_bgr
        else:
            gray = cv2.cvtColor(image_bgr, cv2.COLOR_BGR2GRAY)
            brightest = image_bgr
        H, W = gray.shape
        blobs, labels = self._blobs(gray, brightest)
        out = []
        for chain in self._chains(blobs, H):
            if len(chain) == 1 and (chain[0].h < self.min_lone_height_px or chain[0].area < 0.55 * chain[0].w * chain[0].h):
                continue
            # the chain's hull: the hull of its windows' hulls
            pts = np.concatenate([pixel_hull(labels[b.v0:b.v1, b.u0:b.u1] == b.label, (b.u0, b.v0))
                                  for b in chain]).astype(np.float32)
            hull = cv2.convexHull(pts).reshape(-1, 2).astype(np.float64)
            inst = instance_from_polygon(hull, (H, W), score=len(chain) / (len(chain) + 1.0), windows=len(chain))
            if inst is not None:
                out.append(inst)
        return out


#: A far car the network misses is narrower than this (frame pixels): past 90 m seen along its side,
#: 14-30 px; what is wider, the network has seen.
SECOND_LOOK_MAX_WIDTH_PX = 40
_SECOND_LOOK_SHRINK = 4


def _overlaps(box, boxes, grow: int) -> bool:
    u0, v0, u1, v1 = box
    return any(u0 < b[2] + grow and b[0] - grow < u1 and v0 < b[3] + grow and b[1] - grow < v1 for b in boxes)


def second_look(image_bgr: np.ndarray, claimed: list[Instance], *, shrunk: np.ndarray | None = None,
                max_width_px: int = SECOND_LOOK_MAX_WIDTH_PX, classical: ClassicalSegmenter | None = None) -> list[Instance]:
    """Small bands, by the classical segmenter's rules, where no instance of ``claimed`` is (a network's misses).

    Lit blobs are looked for on a shrunk frame (``shrunk``: the frame a
    network was given, any size; else the frame shrunk four times), outside the
    claimed boxes, at the lit level of its pixels; each candidate's
    neighbourhood is then segmented at full resolution with that level. Bands
    wider than ``max_width_px`` are left to the network. The instances are
    marked ``second_look``.
    """
    seg = classical or ClassicalSegmenter()
    H, W = image_bgr.shape[:2]
    if shrunk is None:
        shrunk = cv2.resize(image_bgr, (W // _SECOND_LOOK_SHRINK, H // _SECOND_LOOK_SHRINK), interpolation=cv2.INTER_AREA)
    small = cv2.cvtColor(shrunk, cv2.COLOR_BGR2GRAY) if shrunk.ndim == 3 else shrunk
    sy, sx = H / small.shape[0], W / small.shape[1]
    t = seg.level(small)
    lit = (small > t // 2).astype(np.uint8)
    boxes = [i.box for i in claimed]
    for u0, v0, u1, v1 in boxes:
        lit[max(int(v0 / sy) - 1, 0):int(np.ceil(v1 / sy)) + 1, max(int(u0 / sx) - 1, 0):int(np.ceil(u1 / sx)) + 1] = 0
    n, _, stats, _ = cv2.connectedComponentsWithStats(lit, connectivity=8)
    at_level = _with_level(seg, t)
    out = []
    for x, y, w, h, _area in stats[1:]:
        if w * sx > max_width_px + 2 * sx or h * sy < seg.min_lone_height_px:
            continue
        U0, V0 = max(int((x - 1) * sx), 0), max(int((y - 1) * sy), 0)
        U1, V1 = min(int(np.ceil((x + w + 1) * sx)), W), min(int(np.ceil((y + h + 1) * sy)), H)
        for inst in at_level.segment(image_bgr[V0:V1, U0:U1]):
            moved = instance_from_polygon(inst.polygon_px + [U0, V0], (H, W), inst.score, inst.windows)
            if moved is None or moved.box[2] - moved.box[0] > max_width_px or _overlaps(moved.box, boxes + [o.box for o in out], 2):
                continue
            out.append(replace(moved, second_look=True))
    return out


def _with_level(seg: ClassicalSegmenter, threshold: int) -> ClassicalSegmenter:
    """The classical segmenter ``seg`` with a fixed lit level (a crop's own Otsu level is not the frame's)."""
    fixed = copy.copy(seg)
    fixed.threshold = threshold
    return fixed


SEGMENTERS = ("classical", "model:MODEL_DIR", "yolov8:PATH.onnx")


def make_segmenter(name: str, *, conf: float = 0.25, iou: float = 0.7, class_: str | int | None = None,
                   threads: int = 2) -> Segmenter:
    """A segmenter by name: ``classical``, ``model:MODEL_DIR`` (our trained BandNet, ``estimate train``),
    or ``yolov8:PATH.onnx`` (an Ultralytics YOLOv8-seg export).

    ``conf``, ``iou`` and ``class_`` (name or index) are the YOLOv8 model's thresholds and class;
    ``threads`` the network's (onnxruntime's) threads.
    """
    if name == "classical":
        return ClassicalSegmenter()
    if name.startswith("model:"):
        from estimator.learned import ModelSegmenter  # onnxruntime only when asked for

        return ModelSegmenter(name.split(":", 1)[1], threads=threads)
    if name.startswith("yolov8:"):
        from estimator.yolov8 import YoloV8Segmenter  # onnxruntime only when asked for

        return YoloV8Segmenter(name.split(":", 1)[1], conf=conf, iou=iou, class_=class_, threads=threads)
    raise ValueError(f"segmenter: must be one of {', '.join(SEGMENTERS)}, got {name!r}")
