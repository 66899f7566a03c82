"""Finding a calibration target's corners in an image, refined to sub-pixel.

One entry point, ``detect_corners``, for the three target types; it accepts
8- and 16-bit, grey and colour images. Corner ids are those of
``calib.targets`` (so ``target_geometry(t).corner(id)`` is the board point).

- checkerboard: OpenCV's classic detector; the order may come out rotated by 180
  degrees for boards whose corner counts allow it (ids are then relative to that start).
- charuco: ``CharucoDetector`` (absolute ids from the markers).
- aprilgrid: ArUco's AprilTag 36h11 detector with the target's tag border, tags
  not on this grid ignored (OpenCV's tag corners sit about a pixel inside the true ones).

Every corner is then refined: ``cornerSubPix`` brings it within a few tenths of a
pixel, and the saddle-point fit of ``calib.saddle`` (a window as large as the
target's clean area about the corner allows, at that corner's own scale) takes it
the rest of the way. A corner the fit rejects (no X-junction in its window) is dropped.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from calib.config.schema import AprilGridTarget, CharucoTarget, CheckerboardTarget
from calib.aprilgrid import complete_grid
from calib.saddle import junction_blur_px, prefilter, prefilter_sigma_px, saddle_refine, window_radius_px
from calib.targets import APRILTAG_DICTIONARY, charuco_board, target_geometry

__all__ = ["Detection", "detect_corners", "to_gray8", "to_gray_float", "spec_hint"]

CRITERIA = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_COUNT, 100, 1e-4)


@dataclass(frozen=True)
class Detection:
    """Corners found in one image. ``ids`` (N,) int, ``q_px`` (N, 2) float."""

    ids: np.ndarray
    q_px: np.ndarray
    tags: int  # markers found (charuco, aprilgrid); 0 for a checkerboard
    image_size: tuple[int, int]
    blur_px: float = float("nan")  # median blur index of the corners (calib.saddle.junction_blur_px)

    @property
    def count(self) -> int:
        return len(self.ids)


def _gray(img: np.ndarray) -> np.ndarray:
    if img.ndim == 3:
        img = cv2.cvtColor(img, cv2.COLOR_BGRA2GRAY if img.shape[2] == 4 else cv2.COLOR_BGR2GRAY)
    return img


def to_gray_float(img: np.ndarray) -> np.ndarray:
    """Any 8/16-bit grey or colour image as float32 grey on the 8-bit scale, with all its bits.

    16-bit (often 10- or 12-bit data in a 16-bit file) is scaled by the largest value
    present, so the picture keeps its own contrast.
    """
    f = _gray(img).astype(np.float32)
    return f if img.dtype == np.uint8 else f * np.float32(255.0 / max(float(f.max()), 1.0))


def to_gray8(img: np.ndarray) -> np.ndarray:
    """Any 8/16-bit grey or colour image as 8-bit grey (what the detectors take)."""
    return _gray(img) if img.dtype == np.uint8 else _to8(to_gray_float(img))


def _to8(gray_f: np.ndarray) -> np.ndarray:
    return np.clip(np.rint(gray_f), 0, 255).astype(np.uint8)


def _refine(gray: np.ndarray, q: np.ndarray, spacing_px: float) -> np.ndarray:
    if len(q) == 0:
        return q
    half = int(np.clip(round(spacing_px / 8.0), 2, 6))
    out = cv2.cornerSubPix(gray, q.reshape(-1, 1, 2).astype(np.float32), (half, half), (-1, -1), CRITERIA)
    return out.reshape(-1, 2).astype(np.float64)


def _saddle(gray_f: np.ndarray, ids: np.ndarray, q: np.ndarray, target):
    """``(ids, q, smoothed image, blur index px)``: corners refined to their saddle points, those the
    fit rejects dropped, the image the fit read (None when there was nothing to refine) and the
    corners' median blur index."""
    if len(q) == 0:
        return ids, q, None, float("nan")
    geo = target_geometry(target)
    radius = window_radius_px(target, np.array([geo.corner(int(i)) for i in ids]), q)
    r_med = float(np.median(radius))
    smooth = prefilter(gray_f, r_med)
    refined, ok = saddle_refine(smooth, q, radius)
    blur = junction_blur_px(smooth, refined[ok], radius[ok], prefilter_sigma_px(r_med)) if ok.any() else np.array([])
    return ids[ok], refined[ok], smooth, float(np.nanmedian(blur)) if np.isfinite(blur).any() else float("nan")


def _spacing(q: np.ndarray) -> float:
    if len(q) < 2:
        return 20.0
    d = np.linalg.norm(q[:, None] - q[None], axis=-1)
    d[d == 0] = np.inf
    return float(np.median(d.min(axis=1)))


def _checkerboard(gray, t: CheckerboardTarget):
    flags = cv2.CALIB_CB_ADAPTIVE_THRESH  # FAST_CHECK misses foreshortened (level) boards; NORMALIZE is slow
    ok, c = cv2.findChessboardCorners(gray, (t.targetCols, t.targetRows), flags=flags)
    if not ok:
        return np.zeros(0, int), np.zeros((0, 2)), 0
    q = c.reshape(-1, 2).astype(np.float64)
    return np.arange(len(q)), _refine(gray, q, _spacing(q)), 0


def _charuco(gray, t: CharucoTarget):
    det = cv2.aruco.CharucoDetector(charuco_board(t))
    corners, ids, _, marker_ids = det.detectBoard(gray)
    tags = 0 if marker_ids is None else len(marker_ids)
    if ids is None or len(ids) == 0:
        return np.zeros(0, int), np.zeros((0, 2)), tags
    q = corners.reshape(-1, 2).astype(np.float64)
    return ids.ravel().astype(int), _refine(gray, q, _spacing(q)), tags


def _aprilgrid(gray, t: AprilGridTarget):
    params = cv2.aruco.DetectorParameters()
    params.markerBorderBits = t.tagBorderBits
    det = cv2.aruco.ArucoDetector(cv2.aruco.getPredefinedDictionary(APRILTAG_DICTIONARY), params)
    corners, ids, _ = det.detectMarkers(gray)
    if ids is None:
        return np.zeros(0, int), np.zeros((0, 2)), 0
    keep = [i for i, k in enumerate(ids.ravel()) if 0 <= k < t.tagCols * t.tagRows]  # other boards' tags: ignored
    if not keep:
        return np.zeros(0, int), np.zeros((0, 2)), 0
    q = np.concatenate([corners[i].reshape(4, 2) for i in keep]).astype(np.float64)
    cid = np.concatenate([4 * int(ids.ravel()[i]) + np.arange(4) for i in keep])
    side = np.median([np.linalg.norm(corners[i].reshape(4, 2)[0] - corners[i].reshape(4, 2)[1]) for i in keep])
    spacing = side * t.tagSpacing * 2  # the corner's white gap and black square: keep the window inside them
    return cid, _refine(gray, q, max(spacing, 16.0)), len(keep)


def detect_corners(image: np.ndarray, target) -> Detection:
    """Corners of ``target`` in ``image`` (any bit depth, grey or colour)."""
    gray_f = to_gray_float(image)  # the saddle fit reads all the bits; the detectors take 8
    gray = _gray(image) if image.dtype == np.uint8 else _to8(gray_f)
    if isinstance(target, CheckerboardTarget):
        ids, q, tags = _checkerboard(gray, target)
    elif isinstance(target, CharucoTarget):
        ids, q, tags = _charuco(gray, target)
    elif isinstance(target, AprilGridTarget):
        ids, q, tags = _aprilgrid(gray, target)
    else:
        raise TypeError(f"not a target: {type(target).__name__}")
    ids, q, smooth, blur = _saddle(gray_f, ids, q, target)
    if isinstance(target, AprilGridTarget) and smooth is not None:
        ids, q, _ = complete_grid(gray_f, smooth, target, ids, q)
        tags = int(np.sum(np.bincount(ids // 4, minlength=1) == 4))  # tags with all four corners
    h, w = gray.shape
    return Detection(ids=ids, q_px=q, tags=tags, image_size=(w, h), blur_px=blur)


def spec_hint(image: np.ndarray, target) -> str | None:
    """When nothing is found, say whether the target file counts squares instead of inner corners."""
    if not isinstance(target, CheckerboardTarget):
        return None
    gray = to_gray8(image)
    c, r = target.targetCols, target.targetRows
    for cc, rr in ((c - 1, r - 1), (c + 1, r + 1)):
        if cc >= 2 and rr >= 2 and cv2.findChessboardCorners(gray, (cc, rr), flags=cv2.CALIB_CB_ADAPTIVE_THRESH)[0]:
            what = "squares" if cc < c else "something smaller than inner corners"
            return (f"found a {cc} x {rr} corner board, not {c} x {r}: targetCols/targetRows count INNER corners "
                    f"(squares minus one); the file seems to count {what}")
    return None
