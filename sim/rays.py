"""Rays through every sub-pixel sample of an image, traced through the distorted camera.

Sample j of S along a pixel row sits at ``u = (j + 0.5) / S - 0.5`` of the
super-sampled grid, so each pixel's S x S samples are centred on it;
``downsample`` averages them back (a box filter, the sensor pixel's area).
"""

from __future__ import annotations

from functools import lru_cache

import cv2
import numpy as np

from calib.camera import CameraModel, unproject_points_z1
from calib.level import R_level_cam

__all__ = ["sample_grid_px", "camera_rays_z1", "level_rays", "downsample"]


def sample_grid_px(width: int, height: int, ss: int) -> np.ndarray:
    """(H*ss, W*ss, 2) pixel coordinates of the sub-pixel samples."""
    u = (np.arange(width * ss) + 0.5) / ss - 0.5
    v = (np.arange(height * ss) + 0.5) / ss - 0.5
    uu, vv = np.meshgrid(u, v)
    return np.stack([uu, vv], axis=-1)


@lru_cache(maxsize=8)
def camera_rays_z1(camera: CameraModel, ss: int) -> np.ndarray:
    """(H*ss, W*ss, 3) float32 camera-frame rays (z = 1) of every sample; cached per camera."""
    w, h = camera.image_size_px
    rays = unproject_points_z1(camera, sample_grid_px(w, h, ss)).astype(np.float32)
    rays.setflags(write=False)
    return rays


def level_rays(camera: CameraModel, ss: int, pitch_rad: float, roll_rad: float) -> np.ndarray:
    """(H*ss, W*ss, 3) float32 level-frame rays (not normalized) of every sample."""
    R = R_level_cam(pitch_rad, roll_rad).astype(np.float32)
    return camera_rays_z1(camera, ss) @ R.T


def downsample(img: np.ndarray, ss: int) -> np.ndarray:
    """Average ss x ss blocks (the pixel's area) of a super-sampled image."""
    if ss == 1:
        return img
    h, w = img.shape[0] // ss, img.shape[1] // ss
    return cv2.resize(img, (w, h), interpolation=cv2.INTER_AREA)
