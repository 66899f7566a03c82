"""The level frame: camera rotation by pitch and roll, rays and points in it.

Pure geometry (numpy only). Level frame: X right, Y down (gravity), Z forward
horizontal, origin at the camera's optical centre (docs/conventions.md).

``R_level_cam = R_pitch(pitch) @ R_roll(roll)``; its columns are the camera
axes expressed in the level frame, so ``p_level = R_level_cam @ p_cam``.
Pitch is positive when the optical axis points below the horizon, roll positive
when the camera's x axis (the image's right side) points below the horizontal.

>>> R = R_level_cam(np.radians(8.0), 0.0)
>>> [round(float(c), 6) for c in R[:, 2]]  # optical axis: forward and down
[0.0, 0.139173, 0.990268]
"""

from __future__ import annotations

import numpy as np

from calib.camera import CameraModel, project_points, unproject_points_z1
from calib.shapes import as_points

__all__ = [
    "R_pitch",
    "R_roll",
    "R_level_cam",
    "rays_level",
    "project_level_points",
    "depression_tan",
    "horizontal_range",
]


def R_pitch(pitch_rad: float) -> np.ndarray:
    """(3, 3) rotation about the X axis: ``[[1,0,0],[0,c,s],[0,-s,c]]``."""
    c, s = np.cos(pitch_rad), np.sin(pitch_rad)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, s], [0.0, -s, c]])


def R_roll(roll_rad: float) -> np.ndarray:
    """(3, 3) rotation about the optical axis: ``[[c,-s,0],[s,c,0],[0,0,1]]``."""
    c, s = np.cos(roll_rad), np.sin(roll_rad)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def R_level_cam(pitch_rad: float, roll_rad: float) -> np.ndarray:
    """(3, 3) rotation mapping camera-frame vectors into the level frame."""
    return R_pitch(pitch_rad) @ R_roll(roll_rad)


def rays_level(camera: CameraModel, q_px, pitch_rad: float, roll_rad: float) -> np.ndarray:
    """Unit direction of the ray through each distorted pixel, in the level frame.

    Parameters
    ----------
    camera : CameraModel
    q_px : (..., 2) float
    pitch_rad, roll_rad : float

    Returns
    -------
    v_level : (..., 3) float
        Unit vectors.
    """
    p_z1 = unproject_points_z1(camera, q_px)
    v = p_z1 @ R_level_cam(pitch_rad, roll_rad).T
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def project_level_points(camera: CameraModel, p_level, pitch_rad: float, roll_rad: float) -> np.ndarray:
    """Project level-frame points into distorted pixels.

    Parameters
    ----------
    camera : CameraModel
    p_level : (..., 3) float
    pitch_rad, roll_rad : float

    Returns
    -------
    q_px : (..., 2) float
        NaN for points behind the camera.
    """
    p_level = as_points(p_level, 3, "p_level")
    p_cam = p_level @ R_level_cam(pitch_rad, roll_rad)  # R^T p, row-vector form
    return project_points(camera, p_cam)


def depression_tan(v_level) -> np.ndarray:
    """Tangent of each ray's angle below the horizon, ``Y / sqrt(X^2 + Z^2)``.

    Parameters
    ----------
    v_level : (..., 3) float

    Returns
    -------
    tan_a : (...) float
    """
    v = as_points(v_level, 3, "v_level")
    return v[..., 1] / np.hypot(v[..., 0], v[..., 2])


def horizontal_range(p_level) -> np.ndarray:
    """Horizontal distance ``sqrt(X^2 + Z^2)`` of level-frame points.

    Parameters
    ----------
    p_level : (..., 3) float

    Returns
    -------
    range_m : (...) float
    """
    p = as_points(p_level, 3, "p_level")
    return np.hypot(p[..., 0], p[..., 2])
