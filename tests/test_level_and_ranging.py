"""Level frame, exact and approximate ranging, vertical directions: against known truth."""

import numpy as np
import pytest

from calib.camera import CameraModel
from calib.level import R_level_cam, R_pitch, R_roll, depression_tan, horizontal_range, project_level_points, rays_level
from calib.ranging import (
    range_approx_pinhole,
    range_from_depression_tans,
    range_from_edge_pixels,
    vertical_direction_px,
    vertical_vanishing_point_px,
)

CAM = CameraModel((1280, 720), 2950.0, 2950.0, 641.0, 358.0, (-0.12, 0.4, 2e-4, -3e-4, 0.0))
PITCH, ROLL = np.radians(8.0), np.radians(0.3)


def test_conventions_of_docs_conventions_md():
    R = R_level_cam(np.radians(8.0), 0.0)
    assert np.allclose(R[:, 2], [0.0, np.sin(np.radians(8.0)), np.cos(np.radians(8.0))])  # optical axis below horizon
    Rr = R_level_cam(0.0, np.radians(2.0))
    assert Rr[1, 0] > 0  # positive roll: camera x axis (image right) points down
    for R in (R_pitch(0.3), R_roll(-0.2), R_level_cam(0.14, 0.01)):
        assert np.allclose(R @ R.T, np.eye(3)) and np.isclose(np.linalg.det(R), 1.0)


def test_level_projection_round_trip():
    rng = np.random.default_rng(0)
    q = rng.uniform([0, 0], [1279, 719], size=(200, 2))
    v = rays_level(CAM, q, PITCH, ROLL)
    p = v * rng.uniform(5, 150, size=(200, 1))
    assert np.abs(project_level_points(CAM, p, PITCH, ROLL) - q).max() < 1e-6
    assert np.allclose(np.linalg.norm(v, axis=-1), 1.0)


def test_principal_ray_depression_is_the_pitch():
    v = rays_level(CameraModel((1280, 720), 2950.0, 2950.0, 639.5, 359.5), [639.5, 359.5], PITCH, 0.0)
    assert np.isclose(np.degrees(np.arctan(depression_tan(v))), 8.0)


@pytest.mark.parametrize("range_m, lateral_m", [(15.0, 3.6), (40.0, 4.0), (90.0, -3.8)])
def test_exact_range_recovers_truth_and_approx_is_biased(range_m, lateral_m):
    """A vertical window edge 0.793 m tall, 1.85-2.65 m above rail, camera 3.5 m up."""
    cam_h, bottom, height = 3.5, 1.85, 0.793
    z = np.sqrt(range_m**2 - lateral_m**2)
    p_top = np.array([lateral_m, cam_h - (bottom + height), z])  # level frame, Y down from the camera
    p_bot = np.array([lateral_m, cam_h - bottom, z])
    pitch = np.radians(8.0 if range_m < 50 else 1.5)
    q_top = project_level_points(CAM, p_top, pitch, ROLL)
    q_bot = project_level_points(CAM, p_bot, pitch, ROLL)
    got = range_from_edge_pixels(CAM, q_top, q_bot, height, pitch, ROLL)
    assert abs(got - range_m) < 1e-6
    assert np.isclose(horizontal_range(p_top), range_m)
    approx = range_approx_pinhole(height, CAM.fy, np.linalg.norm(q_bot - q_top))
    assert abs(approx - range_m) > 1e-3  # the paper's model is not exact for a pitched camera


def test_range_is_nan_not_negative_for_impossible_edges():
    assert np.isnan(range_from_depression_tans(0.2, 0.1, 0.8))
    assert np.isnan(range_approx_pinhole(0.8, 2950.0, 0.0))


def test_vertical_direction_follows_world_verticals():
    rng = np.random.default_rng(1)
    q = rng.uniform([0, 0], [1279, 719], size=(50, 2))
    d = vertical_direction_px(CAM, q, PITCH, ROLL)
    # the image of the vertical line through q passes through q + t d for small t
    v = rays_level(CAM, q, PITCH, ROLL) * 30.0
    lower = project_level_points(CAM, v + [0.0, 0.3, 0.0], PITCH, ROLL)
    chord = (lower - q) / np.linalg.norm(lower - q, axis=-1, keepdims=True)
    assert np.degrees(np.arccos(np.clip((chord * d).sum(-1), -1, 1))).max() < 0.05
    assert (d[:, 1] > 0).all()  # pointing down the image


def test_vanishing_point_of_verticals_is_far_below_for_a_downward_pitch():
    vp = vertical_vanishing_point_px(CAM, PITCH, 0.0)
    assert np.isclose(vp[0], CAM.cx) and np.isclose(vp[1], CAM.cy + CAM.fy / np.tan(PITCH))
    assert np.isinf(vertical_vanishing_point_px(CAM, 0.0, 0.0)).any()
