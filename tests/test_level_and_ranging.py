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


# ------------------------------------------------------------ issue 16: closed forms worked out by hand


def test_approx_range_is_height_times_focal_over_pixel_height():
    import warnings

    # 0.793 m x 2950 px = 2339.35 m px, over 58.5, 29.25 and 117 px
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no RuntimeWarning, also for h <= 0
        got = range_approx_pinhole(0.793, 2950.0, [58.5, 29.25, 117.0, 0.0, -4.0, np.nan])
    assert got[:3] == pytest.approx([2339.35 / 58.5, 2339.35 / 29.25, 2339.35 / 117.0], rel=1e-12)
    assert got[0] == pytest.approx(39.98888888888889, rel=1e-12)
    assert np.isnan(got[3:]).all()  # no range for a zero, negative or unknown height
    # heights per sample broadcast; float32 and integer inputs give float64
    assert range_approx_pinhole(np.array([0.8, 1.6]), 2000.0, 40.0) == pytest.approx([40.0, 80.0], rel=1e-12)
    r32 = range_approx_pinhole(np.float32(0.8), np.float32(2000.0), np.array([40.0, 25.0], np.float32))
    assert r32.dtype == np.float64 and r32 == pytest.approx([40.0, 64.0], rel=1e-6)
    r_int = range_approx_pinhole(2, 3000, np.array([100, 300]))
    assert r_int.dtype == np.float64 and list(r_int) == [60.0, 20.0]


def test_exact_range_is_height_over_the_difference_of_tangents():
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        got = range_from_depression_tans([0.05, -0.01, 0.1, 0.2, 0.3], [0.07, 0.01, 0.1, 0.1, np.nan], 0.8)
    # 0.8 / 0.02 = 40, 0.8 / 0.02 = 40 (a top above the horizon), equal tangents and a bottom above the top: none
    assert got[:2] == pytest.approx([40.0, 40.0], rel=1e-9) and np.isnan(got[2:]).all()
    t_top, t_bottom, h = 0.0312, 0.0539, np.array([0.793, 1.0])
    assert range_from_depression_tans(t_top, t_bottom, h) == pytest.approx(h / 0.0227, rel=1e-12)
    r32 = range_from_depression_tans(np.float32(0.25), np.array([0.5, 0.75], np.float32), np.float32(1.0))
    assert r32.dtype == np.float64 and r32 == pytest.approx([4.0, 2.0], rel=1e-12)  # 0.25, 0.5, 0.75 exact in float32
    # float32 tangents are subtracted in float64 (in float32 0.0537 - 0.01 is 4e-8 off)
    t_top, t_bottom = np.float32(0.01), np.float32(0.0537)
    want = 0.8 / (float(t_bottom) - float(t_top))
    assert range_from_depression_tans(t_top, t_bottom, 0.8) == pytest.approx(want, rel=1e-12)
    r_int = range_from_depression_tans(0, np.array([1, 2]), 3)
    assert r_int.dtype == np.float64 and list(r_int) == [3.0, 1.5]
    assert range_from_depression_tans(0.1, 0.1 + 0.8 / 12.5, 0.8) == pytest.approx(12.5, rel=1e-12)


@pytest.mark.xfail(strict=True, raises=AssertionError, reason="no shape check: numpy's broadcast error names no argument (issue 16 report)")
def test_ranges_of_unmatched_shapes_name_the_argument():
    with pytest.raises(ValueError, match="tan_bottom"):
        range_from_depression_tans(np.zeros(3), np.ones(4), 0.8)


def test_vertical_direction_is_a_unit_vector_per_point_along_the_last_axis():
    for shape in ((3, 2), (7, 2), (4, 5, 2), (2,)):
        q = np.random.default_rng(4).uniform([0, 0], [1279, 719], size=shape)
        d = vertical_direction_px(CAM, q, PITCH, ROLL)
        assert d.shape == q.shape
        assert np.allclose(np.linalg.norm(d, axis=-1), 1.0, atol=1e-12)
    from calib.shapes import ShapeError

    with pytest.raises(ShapeError, match=r"q_px: expected shape \(\.\.\., 2\), got \(5, 3\)"):
        vertical_direction_px(CAM, np.zeros((5, 3)), PITCH, ROLL)
    with pytest.raises(ValueError, match="q_px"):
        vertical_direction_px(CAM, 3.0, PITCH, ROLL)


# an undistorted camera with fx != fy and an offset principal point
PINHOLE = CameraModel((1280, 720), 2900.0, 3050.0, 655.0, 341.0)


@pytest.mark.parametrize("pitch_deg, roll_deg", [(8.0, 0.0), (8.0, 2.5), (5.0, -1.5), (-3.0, 1.0)])
def test_vertical_vanishing_point_in_closed_form(pitch_deg, roll_deg):
    """Down (0, 1, 0) in the camera frame is R_roll^T R_pitch^T (0, 1, 0) = (sin r cos p, cos r cos p, sin p):

    it meets the image at (cx + fx sin r / tan p, cy + fy cos r / tan p), below the image for a downward pitch.
    """
    from calib.ranging import vertical_vanishing_point_h

    p, r = np.radians(pitch_deg), np.radians(roll_deg)
    want = [PINHOLE.cx + PINHOLE.fx * np.sin(r) / np.tan(p), PINHOLE.cy + PINHOLE.fy * np.cos(r) / np.tan(p)]
    assert vertical_vanishing_point_px(PINHOLE, p, r) == pytest.approx(want, rel=1e-12)
    qh = vertical_vanishing_point_h(PINHOLE, p, r)
    down = [np.sin(r) * np.cos(p), np.cos(r) * np.cos(p), np.sin(p)]
    want_h = [PINHOLE.fx * down[0] + PINHOLE.cx * down[2], PINHOLE.fy * down[1] + PINHOLE.cy * down[2], down[2]]
    assert qh == pytest.approx(want_h, abs=1e-12)
    # without distortion the image of every vertical line is the straight line to that point, pointing down
    q = np.array([[100.0, 50.0], [640.0, 360.0], [1200.0, 700.0], [20.0, 690.0]])
    d = vertical_direction_px(PINHOLE, q, p, r)
    to_vp = (np.array(want) - q) * np.sign(np.tan(p))  # towards it for a downward pitch, away for an upward
    assert d == pytest.approx(to_vp / np.linalg.norm(to_vp, axis=-1, keepdims=True), abs=1e-6)


def test_a_level_camera_has_its_vertical_vanishing_point_at_infinity():
    from calib.ranging import vertical_vanishing_point_h

    r = np.radians(2.0)
    qh = vertical_vanishing_point_h(PINHOLE, 0.0, r)
    assert qh == pytest.approx([PINHOLE.fx * np.sin(r), PINHOLE.fy * np.cos(r), 0.0], abs=1e-12)
    # the verticals are parallel: along (fx sin r, fy cos r) at every pixel
    d = vertical_direction_px(PINHOLE, [[10.0, 10.0], [900.0, 500.0], [1270.0, 100.0]], 0.0, r)
    want = np.array([PINHOLE.fx * np.sin(r), PINHOLE.fy * np.cos(r)])
    assert d == pytest.approx(np.tile(want / np.linalg.norm(want), (3, 1)), abs=1e-6)


def test_zero_over_zero_is_nan_without_a_warning():
    import warnings

    from calib.ranging import range_approx_pinhole, range_from_depression_tans

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert np.isnan(range_from_depression_tans(0.1, 0.1, 0.0))
        assert np.isnan(range_approx_pinhole(0.0, 1000.0, 0.0))


def test_a_band_under_a_pixel_high_is_still_ranged_by_the_papers_formula():
    from calib.ranging import range_approx_pinhole

    assert range_approx_pinhole(0.8, 1000.0, 0.5) == pytest.approx(1600.0)


def test_a_level_camera_has_its_vertical_vanishing_point_at_infinity_without_a_warning():
    import warnings

    from calib.ranging import vertical_vanishing_point_px

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        vp = vertical_vanishing_point_px(CAM, 0.0, 0.0)
    assert not np.all(np.isfinite(vp))


def test_the_vertical_direction_is_the_tangent_of_the_projected_vertical_even_in_a_strong_lens_corner():
    from calib.ranging import vertical_direction_px

    cam = CameraModel((1280, 720), 800.0, 802.0, 630.0, 370.0, (-0.32, 0.12, 1e-3, -8e-4, -0.02))
    pitch, roll = 0.14, 0.01
    q = np.array([[20.0, 20.0], [1260.0, 700.0], [40.0, 690.0]])
    v = rays_level(cam, q, pitch, roll) * 12.0  # points 12 m out along each pixel's ray
    eps = np.array([0.0, 1e-5, 0.0])
    t = project_level_points(cam, v + eps, pitch, roll) - project_level_points(cam, v - eps, pitch, roll)
    t /= np.linalg.norm(t, axis=-1, keepdims=True)
    d = vertical_direction_px(cam, q, pitch, roll)
    angle = np.degrees(np.arccos(np.clip((d * t).sum(-1), -1.0, 1.0)))
    assert np.all(angle < 0.01), angle  # a one-sided half-pixel step: 0.006-0.008 deg here
