"""The calibration's covariance: its sigmas are OpenCV's, its correlations what a Monte Carlo over
sessions shows; the joint covariance with the mounting is what sampling the model gives; blurred views."""

import numpy as np
import pytest

from calib.camera import CameraModel

from calib.covariance import (INTRINSIC_NAMES, ParameterCovariance, intrinsic_vector, joint_with_mounting,
                              with_intrinsics)
from calib.intrinsics import View, blurred_views, solve
from test_intrinsics import CAM, K_NAMES, views_for


def test_the_covariance_s_sigmas_are_opencv_s():
    sol = solve(views_for(CAM, 14, np.random.default_rng(4)), CAM.image_size_px, "k1k2p1p2k3", 2950.0)
    cov = sol.covariance
    assert cov.names == ("fx", "fy", "cx", "cy", *K_NAMES)
    for name, s in zip(cov.names, cov.std):
        assert s == pytest.approx(sol.std[name], rel=0.01)  # OpenCV's own computation (calibrateCameraExtended)


def test_correlations_are_the_spread_over_sessions():
    """fx with fy, and cx with p2 (decentering trades against the principal point), as 40 sessions show."""
    est, cors = [], []
    for i in range(40):
        sol = solve(views_for(CAM, 12, np.random.default_rng(100 + i)), CAM.image_size_px, "k1k2p1p2k3", 2950.0)
        est.append(intrinsic_vector(sol.camera, sol.covariance.names))
        cors.append(sol.covariance.correlation)
    empirical = np.corrcoef(np.array(est).T)
    reported = np.median(cors, axis=0)
    names = sol.covariance.names
    for a, b in (("fx", "fy"), ("cx", "p2"), ("cy", "p1")):
        i, j = names.index(a), names.index(b)
        assert abs(reported[i, j]) > 0.5  # strong: a test of something
        assert empirical[i, j] == pytest.approx(reported[i, j], abs=0.2)


def test_the_joint_covariance_with_pitch_is_what_sampling_gives():
    rng = np.random.default_rng(1)
    A = rng.normal(size=(4, 4))
    C = A @ A.T + 0.1 * np.eye(4)
    G = rng.normal(size=(2, 4))
    M = np.array([[0.3, 0.05], [0.05, 0.2]])
    joint = joint_with_mounting(ParameterCovariance(("fx", "fy", "cx", "cy"), C), M, G)
    theta = rng.multivariate_normal(np.zeros(4), C, 200000)
    mount = theta @ G.T + rng.multivariate_normal(np.zeros(2), M, len(theta))
    sample = np.cov(np.hstack([theta, mount]).T)
    assert joint.names == ("fx", "fy", "cx", "cy", "pitch", "roll")
    np.testing.assert_allclose(joint.matrix, sample, atol=0.03 * np.abs(sample).max())


def test_std_and_correlation_rebuild_the_matrix():
    cov = ParameterCovariance(("fx", "cy", "pitch"), np.array([[4.0, 1.2, 0.0], [1.2, 1.0, -0.3], [0.0, -0.3, 0.25]]))
    again = ParameterCovariance.from_std_correlation(cov.names, cov.std, cov.correlation)
    np.testing.assert_allclose(again.matrix, cov.matrix)
    assert cov.sigma("cy") == 1.0 and cov.sigma("k1") == 0.0
    assert cov.correlation[0, 1] == pytest.approx(0.6)


def test_moving_one_intrinsic_leaves_the_others():
    moved = with_intrinsics(CAM, ("cy", "k3"), (351.0, 0.01))
    v0, v1 = intrinsic_vector(CAM, INTRINSIC_NAMES), intrinsic_vector(moved, INTRINSIC_NAMES)
    changed = [n for n, a, b in zip(INTRINSIC_NAMES, v0, v1) if a != b]
    assert changed == ["cy", "k3"] and moved.cy == 351.0 and moved.dist[4] == 0.01
    four = CameraModel((640, 480), 500.0, 500.0, 320.0, 240.0, (0.1, 0.0, 0.0, 0.0))
    assert with_intrinsics(four, ("k3",), (0.02,)).dist == (0.1, 0.0, 0.0, 0.0, 0.02)  # padded to reach k3


def _view(name, blur):
    return View(name, np.arange(4), np.zeros((4, 3)), np.zeros((4, 2)), blur)


def test_a_view_blurred_beyond_twice_the_median_and_a_pixel_more_is_rejected():
    views = [_view(f"v{i}", b) for i, b in enumerate((1.0, 1.0, 1.0, 0.9, 3.0, 2.05, 1.95))]
    rejected = [r["view"] for r in blurred_views(views)]
    assert rejected == ["v4", "v5"]  # median 1.0: over max(2.0, 2.0)
    assert "blurred 3.0 px" in blurred_views(views)[0]["reason"]
    sharp = [_view(f"v{i}", b) for i, b in enumerate((0.4, 0.45, 0.5, 1.3))]  # 1.3 < 0.45 + 1
    assert blurred_views(sharp) == []
    assert blurred_views([_view("a", 1.0), _view("b", None), _view("c", 9.0)]) == []  # too few measured


def test_moving_an_intrinsic_keeps_a_thin_prism_camera_s_twelve_coefficients():
    twelve = CameraModel((640, 480), 500.0, 500.0, 320.0, 240.0, tuple(0.01 * (i + 1) for i in range(12)))
    moved = with_intrinsics(twelve, ("cy", "k6"), (241.0, 0.5))
    assert moved.cy == 241.0 and moved.dist[7] == 0.5
    assert moved.dist[:7] == twelve.dist[:7] and moved.dist[8:] == twelve.dist[8:]


def test_a_pre_version_4_pitch_sigma_is_not_joined_by_the_principal_point_twice():
    """A pitch measured before version 4 holds cy's part in its sigma: without mounting.covariance the
    ranging covariance leaves cx and cy out (and keeps the rest, the pitch sigma as stated)."""
    from calib.config.schema import Camera, Covariance, Mounting
    from estimator.train_setup import calibration_covariance

    cam = Camera(image_size=(1280, 720), fx=2950.0, fy=2950.0, cx=640.0, cy=360.0, dist=(-0.1, 0.2, 0.0, 0.0),
                 covariance=Covariance(parameters=("fx", "fy", "cx", "cy", "k1", "k2"), std=(1.0, 1.0, 0.5, 0.6, 1e-3, 1e-2)))
    cov = calibration_covariance(cam, Mounting(pitch_deg=8.0, roll_deg=0.1, pitch_std_deg=0.01, roll_std_deg=0.02))
    assert cov.names == ("fx", "fy", "k1", "k2", "pitch", "roll")
    assert cov.sigma("pitch") == pytest.approx(np.radians(0.01)) and cov.sigma("k2") == pytest.approx(1e-2)


def test_the_projection_uncertainty_of_a_principal_point_and_a_focal_length():
    """A pinhole: cx off by s moves every fixed ray's pixel by s; fx off by s moves the pixel at u by
    (u - cx) s / fx; the two fully correlated add, opposed subtract (worst direction: u here)."""
    from calib.covariance import projection_sigma_px

    cam = CameraModel((640, 480), 500.0, 520.0, 320.0, 240.0, (0.0, 0.0, 0.0, 0.0, 0.0))
    q = np.array([[100.0, 240.0], [320.0, 100.0], [600.0, 240.0]])
    np.testing.assert_allclose(projection_sigma_px(cam, ParameterCovariance(("cx",), np.array([[0.25]])), q), 0.5, rtol=1e-6)
    # pitch is no intrinsic: left out, its covariance with fx too
    fx = projection_sigma_px(cam, ParameterCovariance(("fx", "pitch"), np.array([[4.0, 1e-3], [1e-3, 1e-6]])), q)
    np.testing.assert_allclose(fx, np.abs(q[:, 0] - 320.0) * 2.0 / 500.0, rtol=1e-4, atol=1e-9)
    for rho, sign in ((1.0, 1.0), (-1.0, -1.0)):
        both = ParameterCovariance.from_std_correlation(("fx", "cx"), (2.0, 0.5), [[1.0, rho], [rho, 1.0]])
        want = np.abs((q[:, 0] - 320.0) * 2.0 / 500.0 + sign * 0.5)
        np.testing.assert_allclose(projection_sigma_px(cam, both, q), want, rtol=1e-4, atol=1e-6)
    cy = projection_sigma_px(cam, ParameterCovariance(("cy", "k1"), np.diag([0.09, 0.0])), q)
    np.testing.assert_allclose(cy, 0.3, rtol=1e-6)  # a sigma of 0 adds nothing (and is not divided by)
    assert (projection_sigma_px(cam, ParameterCovariance(("pitch",), np.eye(1)), q) == 0).all()


def test_missing_distortion_terms_read_and_are_set_as_zero():
    none = CameraModel((640, 480), 500.0, 500.0, 320.0, 240.0, ())
    assert intrinsic_vector(none, ("k3", "k6", "fx")).tolist() == [0.0, 0.0, 500.0]
    assert with_intrinsics(none, ("k3",), (0.02,)).dist == (0.0, 0.0, 0.0, 0.0, 0.02)
