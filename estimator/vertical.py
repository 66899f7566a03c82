"""The vertical direction of a band from image evidence: the seed paper's method.

Min-area box of the band, local Otsu threshold inside it, Canny, then the
Hough transform: the near-vertical line segments (window side edges) give the
vertical direction. With a calibrated camera the direction is known
analytically (``calib.ranging.vertical_direction_px``); this measurement
only checks it, and is what the seed's method uses.
"""

from __future__ import annotations

import cv2
import numpy as np

__all__ = ["vertical_angle_from_image"]


def vertical_angle_from_image(gray_roi: np.ndarray, mask_roi: np.ndarray, outline_px=None, *,
                              max_tilt_deg: float = 25.0):
    """Angle of the band's vertical edges from the image column, in degrees (+: bottom to the right).

    Parameters
    ----------
    gray_roi : (H, W) uint8
    mask_roi : (H, W) bool
        The band in that region.
    outline_px : (N, 2) float, optional
        The band's outline in the region's pixels (faster than the mask's pixels).

    Returns
    -------
    (angle_deg, n_segments): angle None when no near-vertical segment is found.
    """
    if gray_roi.size == 0 or not mask_roi.any():
        return None, 0
    pts = (np.column_stack(np.nonzero(mask_roi)[::-1]) if outline_px is None else np.asarray(outline_px)).astype(np.float32)
    box = cv2.boxPoints(cv2.minAreaRect(pts))
    inside = np.zeros(mask_roi.shape, np.uint8)
    cv2.fillPoly(inside, [np.rint(box).astype(np.int32)], 1)
    cv2.dilate(inside, np.ones((5, 5), np.uint8), dst=inside)
    vals = gray_roi[inside > 0]
    if vals.size < 16:
        return None, 0
    t, _ = cv2.threshold(vals.reshape(-1, 1), 0, 255, cv2.THRESH_BINARY | cv2.THRESH_OTSU)
    binary = ((gray_roi > t) & (inside > 0)).astype(np.uint8) * 255
    edges = cv2.Canny(binary, 50, 150)
    h = mask_roi.shape[0]
    segs = cv2.HoughLinesP(edges, 1, np.pi / 180, threshold=max(8, h // 4), minLineLength=max(6, h // 3),
                           maxLineGap=3)
    if segs is None:
        return None, 0
    segs = segs.reshape(-1, 4).astype(np.float64)
    du, dv = segs[:, 2] - segs[:, 0], segs[:, 3] - segs[:, 1]
    flip = dv < 0
    du[flip], dv[flip] = -du[flip], -dv[flip]
    ang = np.degrees(np.arctan2(du, dv))
    length = np.hypot(du, dv)
    keep = np.abs(ang) <= max_tilt_deg
    if not keep.any():
        return None, 0
    a, w = ang[keep], length[keep]
    order = np.argsort(a)
    cum = np.cumsum(w[order])
    return float(a[order][np.searchsorted(cum, cum[-1] / 2)]), int(keep.sum())
