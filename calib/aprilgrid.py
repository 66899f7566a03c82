"""Completing a Kalibr AprilGrid: the grid says where the tags the quad detector missed are.

ArUco's detector misses tags in oblique, dim and low-contrast views (its adaptive
threshold and polygon fit lose the quad) though their pixels are perfectly usable. The
tags it did find fix the board's pose in the image; each missing tag's corners are
predicted by a homography fitted to the nearest found tags' corners (local, so the
lens's distortion hardly matters), refined to their saddle points, and the tag is kept
only when its own bits, read through the refined corners, are the code of the tag that
belongs there (at most ``MAX_BIT_ERRORS`` of 36 bits wrong: a grid misplaced by a
tag reads another tag's code, at least 11 bits away in tag36h11). Found tags seed
more, until none is added.
"""

from __future__ import annotations

import cv2
import numpy as np

from calib.saddle import saddle_refine, window_radius_px
from calib.targets import APRILTAG_DICTIONARY, target_geometry

__all__ = ["complete_grid", "read_tag_bits", "MAX_BIT_ERRORS"]

MAX_BIT_ERRORS = 4
NEIGHBOUR_TAGS = 6  # found tags whose corners predict a missing one
MAX_MOVE_OF_RADIUS = 0.8  # a predicted corner may move at most this share of its window to its saddle


def _dictionary():
    return cv2.aruco.getPredefinedDictionary(APRILTAG_DICTIONARY)


def read_tag_bits(img: np.ndarray, corners_px: np.ndarray, marker_bits: int, border_bits: int) -> np.ndarray | None:
    """The data bits (marker_bits, marker_bits) of the tag whose outer corners (tl, tr, br, bl) are
    ``corners_px``, read from ``img`` (float grey): each cell's centre half averaged, thresholded
    half-way between the black border's and the white gap's levels. None when the tag has no contrast."""
    n = marker_bits + 2 * border_bits
    square = np.array([[0, 0], [n, 0], [n, n], [0, n]], np.float64)
    H = cv2.getPerspectiveTransform(square.astype(np.float32), np.asarray(corners_px, np.float32))
    sub = (np.arange(3) - 1) * 0.2  # 3 x 3 samples in the cell's centre
    cells = np.arange(-1, n + 1) + 0.5  # one ring of cells outside the tag: the white gap
    cx, cy, sx, sy = np.meshgrid(cells, cells, sub, sub, indexing="ij")
    pts = np.stack([(cy + sy).ravel(), (cx + sx).ravel()], -1)  # x = column, y = row
    q = cv2.perspectiveTransform(pts[None].astype(np.float64), H)[0]
    val = cv2.remap(img, q[:, 0:1].astype(np.float32), q[:, 1:2].astype(np.float32), cv2.INTER_LINEAR,
                    borderMode=cv2.BORDER_REPLICATE).reshape(n + 2, n + 2, 9).mean(-1)
    ring = np.zeros((n + 2, n + 2), bool)
    ring[0], ring[-1], ring[:, 0], ring[:, -1] = True, True, True, True
    border = np.zeros_like(ring)
    border[1:-1, 1:-1] = True
    border[1 + border_bits:-1 - border_bits, 1 + border_bits:-1 - border_bits] = False
    white, black = float(np.median(val[ring])), float(np.median(val[border]))
    if white - black <= 0:
        return None
    data = val[1 + border_bits:-1 - border_bits, 1 + border_bits:-1 - border_bits]
    return (data > 0.5 * (white + black)).astype(np.uint8)


def complete_grid(img: np.ndarray, smooth: np.ndarray, target, ids: np.ndarray,
                  q_px: np.ndarray) -> tuple[np.ndarray, np.ndarray, int]:
    """Add the tags of ``target`` (an AprilGrid) missing from the refined corners ``ids``, ``q_px``.

    ``img``: the float grey image (its bits are read there); ``smooth``: the same
    prefiltered for the saddle fit (``calib.saddle.prefilter``). Returns ``(ids, q_px,
    tags added)``; the corners of tags found whole are left as they are (a tag missing a
    corner is predicted anew, all four).
    """
    geo = target_geometry(target)
    n_tags = target.tagCols * target.tagRows
    d = _dictionary()
    have = {int(i): q for i, q in zip(ids, q_px)}
    tags = {i // 4 for i in have if all(4 * (i // 4) + k in have for k in range(4))}
    if len(tags) < 2:
        return ids, q_px, 0
    tag_rc = {t: divmod(t, target.tagCols) for t in range(n_tags)}
    h, w = img.shape[:2]
    added, grew = 0, True
    while grew:  # a tag that failed may succeed once nearer tags are found: try again after growth
        grew = False
        missing = [t for t in range(n_tags) if t not in tags]
        for t in sorted(missing, key=lambda m: min(np.hypot(*np.subtract(tag_rc[m], tag_rc[s])) for s in tags)):
            near = sorted(tags, key=lambda s: np.hypot(*np.subtract(tag_rc[t], tag_rc[s])))[:NEIGHBOUR_TAGS]
            src = np.array([geo.corner(4 * s + k)[:2] for s in near for k in range(4)])
            dst = np.array([have[4 * s + k] for s in near for k in range(4)])
            H, _ = cv2.findHomography(src, dst, 0)
            if H is None:
                continue
            board = np.array([geo.corner(4 * t + k) for k in range(4)])
            guess = cv2.perspectiveTransform(board[None, :, :2], H)[0]
            if not ((guess >= 2).all() and (guess[:, 0] <= w - 3).all() and (guess[:, 1] <= h - 3).all()):
                continue
            radius = window_radius_px(target, np.vstack([src, board[:, :2]]), np.vstack([dst, guess]))[-4:]
            q, ok = saddle_refine(smooth, guess, radius)
            if not ok.all() or (np.linalg.norm(q - guess, axis=1) > MAX_MOVE_OF_RADIUS * radius).any():
                continue
            bits = read_tag_bits(img, q, d.markerSize, target.tagBorderBits)  # tagSize spans the black border
            code = cv2.aruco.Dictionary.getBitsFromByteList(d.bytesList[t:t + 1], d.markerSize)
            if bits is None or int((bits != code).sum()) > MAX_BIT_ERRORS:
                continue
            for k in range(4):
                have[4 * t + k] = q[k]
            tags.add(t)
            added += 1
            grew = True
    order = sorted(have)
    return np.array(order, int), np.array([have[i] for i in order], np.float64).reshape(-1, 2), added

