"""Calibration targets as drawn and as measured: images, corner positions, ids.

Drawing a board is a property of the target definition, so it lives here; the
renderer (``sim``) and the printable-target command both use it.

Board frame (all target types): origin at the top-left corner of the pattern
as printed and seen from the front, x right, y down, z into the board (so a
board facing the camera has its z axis pointing away from it). Lengths in
metres. A drawn image maps pixel centre (i, j) to board point
``((i + 0.5) / px_per_m - margin_m, (j + 0.5) / px_per_m - margin_m)``.

Corner ids, as a detector reports them:
- checkerboard: ``row * targetCols + col`` over the inner corners, row 0 at the top;
- charuco: OpenCV's ChArUco corner ids (``CharucoBoard.getChessboardCorners`` order);
- aprilgrid: ``4 * tag_id + k`` with k = 0, 1, 2, 3 the tag's top-left, top-right,
  bottom-right, bottom-left corner (OpenCV's marker corner order). Tag ids run
  row-major from the bottom-left tag, as Kalibr numbers them; each tag is drawn
  with ``tagBorderBits`` of black border inside ``tagSize``, and black squares of
  ``tagSpacing * tagSize`` at its four corners.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from calib.config.schema import AprilGridTarget, CharucoTarget, CheckerboardTarget

__all__ = ["TargetGeometry", "target_geometry", "draw_target", "printable_scale", "aruco_dictionary",
           "charuco_board", "APRILTAG_DICTIONARY"]

APRILTAG_DICTIONARY = cv2.aruco.DICT_APRILTAG_36h11

Target = AprilGridTarget | CheckerboardTarget | CharucoTarget


@dataclass(frozen=True)
class TargetGeometry:
    """Where a target's corners are on the board.

    Attributes
    ----------
    size_m : (float, float)
        Width and height of the pattern area (no margin).
    corners_m : (N, 3) float
        Corner positions in the board frame (z = 0).
    corner_ids : (N,) int
        The id a detector reports for each corner.
    """

    size_m: tuple[float, float]
    corners_m: np.ndarray
    corner_ids: np.ndarray

    def corner(self, corner_id: int) -> np.ndarray:
        """(3,) board position of one corner id."""
        idx = np.flatnonzero(self.corner_ids == corner_id)
        if idx.size == 0:
            raise KeyError(f"corner id {corner_id} is not on this target")
        return self.corners_m[idx[0]]


def aruco_dictionary(name: str):
    return cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, name))


def charuco_board(t: CharucoTarget):
    board = cv2.aruco.CharucoBoard((t.squaresX, t.squaresY), t.squareSize, t.markerSize,
                                   aruco_dictionary(t.dictionary))
    board.setLegacyPattern(t.legacyPattern)
    return board


def _april_layout(t: AprilGridTarget):
    """Top-left board position of each tag, by tag id (Kalibr: ids from the bottom-left)."""
    step = t.tagSize * (1.0 + t.tagSpacing)
    gap = t.tagSpacing * t.tagSize
    out = {}
    for row_from_bottom in range(t.tagRows):
        for col in range(t.tagCols):
            tag_id = row_from_bottom * t.tagCols + col
            row_from_top = t.tagRows - 1 - row_from_bottom
            out[tag_id] = (gap + col * step, gap + row_from_top * step)
    return out


def junction_clear_m(t: Target) -> float:
    """Radius about each corner with no other edge in it (board metres): the room a corner refiner has.

    Checkerboard: half a square. ChArUco: the white margin between a square's edge and
    its marker. AprilGrid: the narrower of the tag's black border and the gap (the small
    square in the gap and the border meet at the corner; data bits lie beyond).
    """
    if isinstance(t, CheckerboardTarget):
        return 0.5 * min(t.rowSpacingMeters, t.colSpacingMeters)
    if isinstance(t, CharucoTarget):
        return 0.5 * (t.squareSize - t.markerSize)
    if isinstance(t, AprilGridTarget):
        bits = cv2.aruco.getPredefinedDictionary(APRILTAG_DICTIONARY).markerSize + 2 * t.tagBorderBits
        return min(t.tagSize * t.tagBorderBits / bits, t.tagSpacing * t.tagSize)
    raise TypeError(f"not a target: {type(t).__name__}")


def target_geometry(t: Target) -> TargetGeometry:
    """Corner positions and ids of a target (see the module docstring for conventions)."""
    if isinstance(t, CheckerboardTarget):
        j, i = np.mgrid[0:t.targetRows, 0:t.targetCols]
        pts = np.stack([(i.ravel() + 1) * t.colSpacingMeters, (j.ravel() + 1) * t.rowSpacingMeters,
                        np.zeros(i.size)], axis=-1)
        size = ((t.targetCols + 1) * t.colSpacingMeters, (t.targetRows + 1) * t.rowSpacingMeters)
        return TargetGeometry(size, pts, np.arange(i.size))
    if isinstance(t, CharucoTarget):
        pts = np.asarray(charuco_board(t).getChessboardCorners(), dtype=np.float64).reshape(-1, 3)
        return TargetGeometry((t.squaresX * t.squareSize, t.squaresY * t.squareSize), pts, np.arange(len(pts)))
    if isinstance(t, AprilGridTarget):
        gap = t.tagSpacing * t.tagSize
        pts, ids = [], []
        for tag_id, (x0, y0) in sorted(_april_layout(t).items()):
            s = t.tagSize
            for k, (dx, dy) in enumerate(((0, 0), (s, 0), (s, s), (0, s))):
                pts.append((x0 + dx, y0 + dy, 0.0))
                ids.append(4 * tag_id + k)
        size = (t.tagCols * t.tagSize + (t.tagCols + 1) * gap, t.tagRows * t.tagSize + (t.tagRows + 1) * gap)
        return TargetGeometry(size, np.array(pts), np.array(ids))
    raise TypeError(f"not a target: {type(t).__name__}")


def _fill_rect(img: np.ndarray, x0_m: float, y0_m: float, w_m: float, h_m: float, ppm: float, margin_m: float,
               value: int = 0) -> None:
    """Fill a board-frame rectangle, pixel-exact when its edges fall on pixel boundaries."""
    c0 = int(round((x0_m + margin_m) * ppm))
    r0 = int(round((y0_m + margin_m) * ppm))
    c1 = int(round((x0_m + w_m + margin_m) * ppm))
    r1 = int(round((y0_m + h_m + margin_m) * ppm))
    img[max(r0, 0):max(r1, 0), max(c0, 0):max(c1, 0)] = value


def draw_target(t: Target, px_per_m: float, margin_m: float = 0.0) -> np.ndarray:
    """The printable target as a grey uint8 image (0 black, 255 white).

    ``px_per_m`` is adjusted by the caller so that the pattern's cells are whole
    pixels (``printable_scale``); edges then fall exactly on pixel boundaries.
    """
    geo = target_geometry(t)
    w = int(round((geo.size_m[0] + 2 * margin_m) * px_per_m))
    h = int(round((geo.size_m[1] + 2 * margin_m) * px_per_m))
    img = np.full((h, w), 255, np.uint8)
    if isinstance(t, CheckerboardTarget):
        for r in range(t.targetRows + 1):
            for c in range(t.targetCols + 1):
                if (r + c) % 2 == 0:  # top-left square black
                    _fill_rect(img, c * t.colSpacingMeters, r * t.rowSpacingMeters, t.colSpacingMeters,
                               t.rowSpacingMeters, px_per_m, margin_m)
        return img
    if isinstance(t, CharucoTarget):
        pw = int(round(geo.size_m[0] * px_per_m))
        ph = int(round(geo.size_m[1] * px_per_m))
        pattern = charuco_board(t).generateImage((pw, ph), marginSize=0, borderBits=1)
        m = int(round(margin_m * px_per_m))
        img[m:m + ph, m:m + pw] = pattern
        return img
    if isinstance(t, AprilGridTarget):
        dictionary = cv2.aruco.getPredefinedDictionary(APRILTAG_DICTIONARY)
        n_bits = dictionary.markerSize + 2 * t.tagBorderBits
        gap = t.tagSpacing * t.tagSize
        for tag_id, (x0, y0) in _april_layout(t).items():
            side = int(round(t.tagSize * px_per_m))
            marker = cv2.aruco.generateImageMarker(dictionary, tag_id, n_bits, borderBits=t.tagBorderBits)
            marker = cv2.resize(marker, (side, side), interpolation=cv2.INTER_NEAREST)
            c0 = int(round((x0 + margin_m) * px_per_m))
            r0 = int(round((y0 + margin_m) * px_per_m))
            img[r0:r0 + side, c0:c0 + side] = marker
            for dx, dy in ((-gap, -gap), (t.tagSize, -gap), (t.tagSize, t.tagSize), (-gap, t.tagSize)):
                _fill_rect(img, x0 + dx, y0 + dy, gap, gap, px_per_m, margin_m)
        return img
    raise TypeError(f"not a target: {type(t).__name__}")


def printable_scale(t: Target, px_per_m: float) -> float:
    """The nearest scale to ``px_per_m`` at which every cell of the pattern is whole pixels."""
    if isinstance(t, CheckerboardTarget):
        cell = min(t.colSpacingMeters, t.rowSpacingMeters)
        units = [t.colSpacingMeters, t.rowSpacingMeters]
    elif isinstance(t, CharucoTarget):
        cell, units = t.squareSize, [t.squareSize]
    else:
        n_bits = cv2.aruco.getPredefinedDictionary(APRILTAG_DICTIONARY).markerSize + 2 * t.tagBorderBits
        cell, units = t.tagSize / n_bits, [t.tagSize / n_bits, t.tagSpacing * t.tagSize]
    px_per_cell = max(1, round(cell * px_per_m))
    scale = px_per_cell / cell
    # other lengths (a spacing, a non-square cell) round to the nearest pixel at this scale
    return scale if all(u * scale > 0.5 for u in units) else px_per_m
