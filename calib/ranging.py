"""Range from the known height of a vertical segment: exact and the paper's approximation.

Pure geometry (numpy only). A window band's upper and lower edges are two
points of one vertical line on the target's side. Their rays, in the level
frame, make depression angles a_top and a_bottom below the horizon; at
horizontal distance D the two points lie D tan(a_top) and D tan(a_bottom)
below the camera, so

    D = H / (tan a_bottom - tan a_top)            (exact, any pitch and roll)

The seed paper (Hao, Tang & Gao 2023) uses D = H f / h, with h the pixel
height of the band: exact only for an undistorted, unpitched camera with the
band at the principal point's height.

>>> round(float(range_approx_pinhole(0.793, 2950.0, 58.5)), 3)
39.989
"""

from __future__ import annotations

import numpy as np

from calib.camera import CameraModel
from calib.level import R_level_cam, depression_tan, project_level_points, rays_level
from calib.shapes import as_points

__all__ = [
    "range_from_depression_tans",
    "range_from_edge_pixels",
    "range_approx_pinhole",
    "vertical_direction_px",
    "vertical_vanishing_point_h",
    "vertical_vanishing_point_px",
]


def range_from_depression_tans(tan_top, tan_bottom, height_m) -> np.ndarray:
    """Horizontal range of a vertical segment of known height.

    Parameters
    ----------
    tan_top, tan_bottom : (...) float
        Tangents of the depression angles of the rays to the segment's top
        and bottom (positive below the horizon).
    height_m : float or (...) float

    Returns
    -------
    range_m : (...) float
        NaN where the bottom ray is not below the top ray.
    """
    diff = np.asarray(tan_bottom, dtype=np.float64) - np.asarray(tan_top, dtype=np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(diff > 0, np.asarray(height_m, dtype=np.float64) / diff, np.nan)


def range_from_edge_pixels(camera: CameraModel, q_top_px, q_bottom_px, height_m, pitch_rad: float,
                           roll_rad: float) -> np.ndarray:
    """Exact range from the distorted pixels of a vertical segment's two ends.

    Parameters
    ----------
    camera : CameraModel
    q_top_px, q_bottom_px : (..., 2) float
        Pixels of the top and bottom end of the same vertical world line.
    height_m : float
    pitch_rad, roll_rad : float

    Returns
    -------
    range_m : (...) float
    """
    t = depression_tan(rays_level(camera, q_top_px, pitch_rad, roll_rad))
    b = depression_tan(rays_level(camera, q_bottom_px, pitch_rad, roll_rad))
    return range_from_depression_tans(t, b, height_m)


def range_approx_pinhole(height_m, f_px, h_px) -> np.ndarray:
    """The seed paper's D = H f / h (no pitch, no distortion, target far away).

    Parameters
    ----------
    height_m : float or (...) float
    f_px : float
    h_px : (...) float
        Pixel height of the segment.
    """
    h = np.asarray(h_px, dtype=np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(h > 0, np.asarray(height_m) * f_px / h, np.nan)


def vertical_vanishing_point_h(camera: CameraModel, pitch_rad: float, roll_rad: float) -> np.ndarray:
    """Where world-vertical lines meet in the undistorted image, homogeneous (finite when level too).

    Returns
    -------
    q_h : (3,) float
        ``(u w, v w, w)`` in ideal pinhole pixels; w = 0 for an exactly level camera.
    """
    down_cam = R_level_cam(pitch_rad, roll_rad).T @ np.array([0.0, 1.0, 0.0])
    return np.array([camera.fx * down_cam[0] + camera.cx * down_cam[2],
                     camera.fy * down_cam[1] + camera.cy * down_cam[2], down_cam[2]])


def vertical_vanishing_point_px(camera: CameraModel, pitch_rad: float, roll_rad: float) -> np.ndarray:
    """Where world-vertical lines meet in the undistorted image (ideal pinhole pixels).

    Returns
    -------
    q_px : (2,) float
        Infinite (inf) components when the camera is exactly level.
    """
    q = vertical_vanishing_point_h(camera, pitch_rad, roll_rad)
    with np.errstate(divide="ignore", invalid="ignore"):
        return q[:2] / q[2]


def vertical_direction_px(camera: CameraModel, q_px, pitch_rad: float, roll_rad: float,
                          step_px: float = 0.5) -> np.ndarray:
    """Image direction of the world-vertical line through each pixel (pointing down).

    Exact with distortion: independent of the depth of the world point,
    since every vertical line through points of one ray lies in one plane
    with the camera centre.

    Parameters
    ----------
    camera : CameraModel
    q_px : (..., 2) float
    pitch_rad, roll_rad : float

    Returns
    -------
    d : (..., 2) float
        Unit vectors in distorted pixel coordinates.
    """
    q_px = as_points(q_px, 2, "q_px")
    v = rays_level(camera, q_px, pitch_rad, roll_rad)  # a point at unit distance
    # a downward step small enough to stay local: about step_px pixels
    step = np.array([0.0, step_px / max(camera.fx, camera.fy), 0.0])
    d = project_level_points(camera, v + step, pitch_rad, roll_rad) - q_px
    return d / np.linalg.norm(d, axis=-1, keepdims=True)
