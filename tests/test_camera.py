"""Camera model: round trips, agreement with OpenCV, shape errors."""

import cv2
import numpy as np
import pytest

from calib.camera import (
    CameraModel,
    distort_normalized,
    distortion_jacobian,
    project_points,
    undistort_normalized,
    undistort_points_px,
    unproject_points_z1,
)
from calib.shapes import ShapeError

W, H = 1280, 720

CAMERAS = {
    # the default telephoto rig: mild barrel distortion
    "weak": CameraModel((W, H), 2950.0, 2951.5, 641.2, 357.8, (-0.12, 0.4, 2e-4, -3e-4, 0.0)),
    # a wide lens with strong barrel distortion and decentering
    "strong": CameraModel((W, H), 800.0, 802.0, 630.0, 370.0, (-0.32, 0.12, 1e-3, -8e-4, -0.02)),
    # OpenCV's rational model
    "rational": CameraModel((W, H), 900.0, 900.0, 640.0, 360.0, (0.4, -0.1, 5e-4, 2e-4, 0.01, 0.75, -0.05, 0.02)),
    # thin prism terms as well
    "prism": CameraModel((W, H), 1000.0, 1000.0, 640.0, 360.0,
                         (-0.2, 0.05, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1e-3, -2e-4, 5e-4, 1e-4)),
    "pinhole": CameraModel((W, H), 1500.0, 1500.0, 639.5, 359.5, ()),
}


def pixel_grid(step=8.0):
    u, v = np.meshgrid(np.arange(-0.5, W, step), np.arange(-0.5, H, step))
    return np.stack([u, v], axis=-1)  # covers the whole image, edges included


@pytest.mark.parametrize("name", sorted(CAMERAS))
def test_round_trip_project_unproject_over_whole_image(name):
    cam = CAMERAS[name]
    q = pixel_grid()
    back = project_points(cam, unproject_points_z1(cam, q))
    assert np.all(np.isfinite(back))
    assert np.abs(back - q).max() < 1e-6


@pytest.mark.parametrize("name", sorted(CAMERAS))
def test_round_trip_unproject_project(name):
    cam = CAMERAS[name]
    rng = np.random.default_rng(1)
    q = rng.uniform([0, 0], [W - 1, H - 1], size=(500, 2))
    p = unproject_points_z1(cam, q) * rng.uniform(1, 100, size=(500, 1))
    p2 = unproject_points_z1(cam, project_points(cam, p))
    np.testing.assert_allclose(p2, p / p[:, 2:], atol=1e-12)


@pytest.mark.parametrize("name", sorted(CAMERAS))
def test_project_matches_cv2_projectPoints(name):
    cam = CAMERAS[name]
    rng = np.random.default_rng(2)
    p = rng.uniform([-4, -2, 5], [4, 2, 60], size=(300, 3))
    ours = project_points(cam, p)
    theirs, _ = cv2.projectPoints(p.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), cam.K, cam.dist_array)
    np.testing.assert_allclose(ours, theirs.reshape(-1, 2), atol=1e-9)


@pytest.mark.parametrize("name", sorted(CAMERAS))
def test_undistort_matches_cv2_undistortPoints_iterated(name):
    # OpenCV 5 folded undistortPointsIter into undistortPoints(..., criteria)
    cam = CAMERAS[name]
    q = pixel_grid(step=40.0).reshape(-1, 2)
    criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 200, 1e-14)
    theirs = cv2.undistortPoints(q.reshape(-1, 1, 2), cam.K, cam.dist_array, P=cam.K, criteria=criteria)
    ours = undistort_points_px(cam, q)
    np.testing.assert_allclose(ours, theirs.reshape(-1, 2), atol=1e-4)


def test_ours_is_more_exact_than_cv2_undistortPoints_default():
    # OpenCV's default runs 5 fixed-point iterations: pixels off near the corners
    cam = CAMERAS["strong"]
    q = pixel_grid(step=40.0).reshape(-1, 2)
    plain = cv2.undistortPoints(q.reshape(-1, 1, 2), cam.K, cam.dist_array).reshape(-1, 2)
    err_cv2 = np.abs(project_points(cam, np.c_[plain, np.ones(len(q))]) - q).max()
    err_ours = np.abs(project_points(cam, unproject_points_z1(cam, q)) - q).max()
    assert err_ours < 1e-6 < err_cv2


def test_jacobian_matches_finite_differences():
    dist = CAMERAS["prism"].dist
    rng = np.random.default_rng(3)
    xy = rng.uniform(-0.6, 0.6, size=(50, 2))
    J = distortion_jacobian(dist, xy)
    eps = 1e-7
    for j in range(2):
        d = np.zeros(2)
        d[j] = eps
        fd = (distort_normalized(dist, xy + d) - distort_normalized(dist, xy - d)) / (2 * eps)
        np.testing.assert_allclose(J[..., :, j], fd, atol=1e-7)


def test_broadcasting_keeps_leading_shape():
    cam = CAMERAS["weak"]
    q = np.zeros((3, 4, 5, 2)) + [100.0, 200.0]
    assert unproject_points_z1(cam, q).shape == (3, 4, 5, 3)
    assert project_points(cam, np.ones((2, 7, 3))).shape == (2, 7, 2)
    assert undistort_normalized(cam.dist, np.zeros(2)).shape == (2,)


def test_points_behind_camera_project_to_nan():
    q = project_points(CAMERAS["weak"], [[0.0, 0.0, -1.0], [0.0, 0.0, 0.0], [0.1, 0.0, 1.0]])
    assert np.isnan(q[:2]).all() and np.isfinite(q[2]).all()


def test_non_convergence_is_nan_not_garbage():
    # far outside any physical image the barrel model folds over: no inverse
    dist = (-0.5, 0.0, 0.0, 0.0, 0.0)
    xy = undistort_normalized(dist, [[5.0, 5.0], [0.1, 0.1]])
    assert np.isnan(xy[0]).all() and np.isfinite(xy[1]).all()


@pytest.mark.parametrize(
    "call, expected, actual",
    [
        (lambda c: project_points(c, np.zeros((4, 2))), "(..., 3)", (4, 2)),
        (lambda c: unproject_points_z1(c, np.zeros((4, 3))), "(..., 2)", (4, 3)),
        (lambda c: undistort_points_px(c, 1.0), "(..., 2)", ()),
    ],
)
def test_shape_errors_are_typed(call, expected, actual):
    with pytest.raises(ShapeError) as exc:
        call(CAMERAS["weak"])
    assert exc.value.expected == expected
    assert exc.value.actual == actual
    assert isinstance(exc.value, ValueError)


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (dict(fx=-1.0), "fx, fy: focal lengths must be positive"),
        (dict(dist=(0.1, 0.2, 0.3)), "dist: length must be one of"),
        (dict(image_size_px=(0, 720)), "image_size_px: width and height must be positive"),
        (dict(cx=float("nan")), "must be finite"),
    ],
)
def test_camera_model_rejects_bad_parameters(kwargs, message):
    base = dict(image_size_px=(W, H), fx=1000.0, fy=1000.0, cx=640.0, cy=360.0, dist=())
    base.update(kwargs)
    with pytest.raises(ValueError, match=message):
        CameraModel(**base)


# ------------------------------------------------------------ every term, one at a time

ONE_TERM = {  # a lens with one distortion term of each kind alone, checked against OpenCV
    "p1 only": (0.0, 0.0, 2e-3, 0.0, 0.0),
    "p2 only": (0.0, 0.0, 0.0, -2e-3, 0.0),
    "k3 only": (0.0, 0.0, 0.0, 0.0, 0.05),
    "k4 only": (0.1, 0.0, 0.0, 0.0, 0.0, 0.3, 0.0, 0.0),
    "k5 only": (0.1, 0.0, 0.0, 0.0, 0.0, 0.0, 0.2, 0.0),
    "k6 only": (0.1, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.2),
    "s1 only": (0.0,) * 8 + (2e-3, 0.0, 0.0, 0.0),
    "s2 only": (0.0,) * 8 + (0.0, 2e-3, 0.0, 0.0),
    "s3 only": (0.0,) * 8 + (0.0, 0.0, 2e-3, 0.0),
    "s4 only": (0.0,) * 8 + (0.0, 0.0, 0.0, 2e-3),
}


@pytest.mark.parametrize("name", sorted(ONE_TERM))
def test_each_distortion_term_alone_matches_cv2_and_its_jacobian_the_finite_differences(name):
    cam = CameraModel((W, H), 1000.0, 1012.0, 650.0, 352.0, ONE_TERM[name])
    rng = np.random.default_rng(5)
    p = np.c_[rng.uniform(-0.5, 0.5, (40, 2)), np.ones(40)] * rng.uniform(2.0, 9.0, (40, 1))
    ref, _ = cv2.projectPoints(p, np.zeros(3), np.zeros(3), cam.K, cam.dist_array)
    np.testing.assert_allclose(project_points(cam, p), ref.reshape(-1, 2), atol=1e-8)
    xy = p[:, :2] / p[:, 2:]
    np.testing.assert_allclose(undistort_normalized(cam.dist, distort_normalized(cam.dist, xy)), xy, atol=1e-12)
    J = distortion_jacobian(cam.dist, xy)
    for j in range(2):
        d = np.zeros(2)
        d[j] = 1e-7
        fd = (distort_normalized(cam.dist, xy + d) - distort_normalized(cam.dist, xy - d)) / 2e-7
        np.testing.assert_allclose(J[..., :, j], fd, atol=1e-7)


@pytest.mark.parametrize("name", sorted(CAMERAS))
def test_every_cameras_jacobian_matches_finite_differences(name):
    dist = CAMERAS[name].dist
    xy = np.random.default_rng(4).uniform(-0.4, 0.4, size=(30, 2))
    J = distortion_jacobian(dist, xy)
    assert J.shape == (30, 2, 2)
    for j in range(2):
        d = np.zeros(2)
        d[j] = 1e-7
        fd = (distort_normalized(dist, xy + d) - distort_normalized(dist, xy - d)) / 2e-7
        np.testing.assert_allclose(J[..., :, j], fd, atol=1e-6)


def test_pixels_use_fx_for_columns_and_fy_for_rows():
    cam = CameraModel((W, H), 1000.0, 1500.0, 600.0, 300.0, ())
    np.testing.assert_allclose(project_points(cam, [0.1, 0.2, 1.0]), [700.0, 600.0])
    np.testing.assert_allclose(undistort_points_px(cam, [[700.0, 600.0]]), [[700.0, 600.0]])
    np.testing.assert_allclose(unproject_points_z1(cam, [700.0, 600.0]), [0.1, 0.2, 1.0])
    lens = CameraModel((W, H), 1000.0, 1500.0, 600.0, 300.0, (-0.1, 0.0, 0.0, 0.0, 0.0))
    q = project_points(lens, [0.1, 0.2, 1.0])  # r2 = 0.05: radial 0.995
    np.testing.assert_allclose(q, [600.0 + 1000.0 * 0.0995, 300.0 + 1500.0 * 0.199])
    np.testing.assert_allclose(undistort_points_px(lens, q), [700.0, 600.0], atol=1e-9)


def test_newton_stopped_early_keeps_only_what_converged():
    dist = CAMERAS["strong"].dist
    xy = np.array([[0.01, 0.01], [0.9, 0.6]])  # near the centre: converged at once; far: needs more steps
    xy_d = distort_normalized(dist, xy)
    full = undistort_normalized(dist, xy_d)
    np.testing.assert_allclose(full, xy, atol=1e-12)
    short = undistort_normalized(dist, xy_d, iterations=2)
    assert np.isnan(short[1]).all()
    np.testing.assert_allclose(short[0], xy[0], atol=1e-12)
    loose = undistort_normalized(dist, xy_d, iterations=6, tol=1e-3)  # stopped by tol, far from 1e-10
    assert np.isnan(loose[1]).all()


def test_no_floating_point_warnings_escape():
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        q = project_points(CAMERAS["weak"], [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 1.0, 0.0], [0.0, 0.0, 2.0]])
        assert np.isnan(q[:3]).all() and np.isfinite(q[3]).all()
        xy = undistort_normalized((-0.5, 0.0, 0.0, 0.0, 0.0), [[5.0, 5.0], [1e200, 1e200], [0.1, 0.1]])
        assert np.isnan(xy[:2]).all() and np.isfinite(xy[2]).all()
        # a rational lens whose denominator vanishes (k4 = -1 at r = 1): no inverse there, and no warning
        assert np.isnan(undistort_normalized((0.0, 0.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0), [[1.0, 0.0]])).all()


def test_parameters_are_stored_as_plain_numbers():
    cam = CameraModel((np.int64(1280), 720.0), 1000.0, 1000.0, 640.0, 360.0, np.array([-0.1, 0.0, 0.0, 0.0, 0.0]))
    assert cam.image_size_px == (1280, 720) and all(type(v) is int for v in cam.image_size_px)
    assert cam.dist == (-0.1, 0.0, 0.0, 0.0, 0.0) and all(type(v) is float for v in cam.dist)
    assert cam.dist_array.dtype == np.float64
    np.testing.assert_array_equal(cam.K, [[1000.0, 0.0, 640.0], [0.0, 1000.0, 360.0], [0.0, 0.0, 1.0]])
    # the smallest valid values are accepted
    CameraModel((1, 1), 0.5, 0.5, 0.0, 0.0)
    for bad in (dict(image_size_px=(1, 0)), dict(fy=0.0), dict(fx=0.0), dict(fy=-1.0)):
        kw = dict(image_size_px=(1, 1), fx=0.5, fy=0.5, cx=0.0, cy=0.0) | bad
        with pytest.raises(ValueError):
            CameraModel(**kw)
    with pytest.raises(ValueError, match=r"^fx, fy, cx, cy, dist: values must be finite$"):
        CameraModel((1, 1), 1.0, 1.0, 0.0, 0.0, (np.inf, 0.0, 0.0, 0.0))
    with pytest.raises(ValueError, match=r"^dist: length must be one of \(0, 4, 5, 8, 12\), got 3$"):
        distort_normalized((0.1, 0.2, 0.3), [0.0, 0.0])


@pytest.mark.parametrize("call, name", [
    (lambda: project_points(CAMERAS["weak"], np.zeros((4, 2))), "p_cam"),
    (lambda: unproject_points_z1(CAMERAS["weak"], np.zeros((4, 3))), "q_px"),
    (lambda: undistort_points_px(CAMERAS["weak"], np.zeros((4, 3))), "q_px"),
    (lambda: distort_normalized(CAMERAS["weak"].dist, np.zeros((4, 3))), "xy"),
    (lambda: distortion_jacobian(CAMERAS["weak"].dist, np.zeros((4, 3))), "xy"),
    (lambda: undistort_normalized(CAMERAS["weak"].dist, np.zeros((4, 3))), "xy_d"),
])
def test_shape_errors_name_the_argument(call, name):
    with pytest.raises(ShapeError) as exc:
        call()
    assert exc.value.name == name and str(exc.value).startswith(f"{name}: expected shape")


def test_newton_converges_quadratically():
    """With the exact Jacobian four steps reach machine precision on a strong lens's far points;
    a Jacobian off in its cross terms converges linearly and is still far off then."""
    dist = CAMERAS["strong"].dist
    xy = np.array([[0.5, 0.35], [0.3, -0.25], [-0.45, 0.3]])
    got = undistort_normalized(dist, distort_normalized(dist, xy), iterations=4)
    np.testing.assert_allclose(got, xy, atol=1e-13)


def test_empty_inputs_give_empty_outputs():
    for name in ("weak", "pinhole"):
        cam = CAMERAS[name]
        assert undistort_normalized(cam.dist, np.zeros((0, 2))).shape == (0, 2)
        assert unproject_points_z1(cam, np.zeros((0, 2))).shape == (0, 3)
        assert project_points(cam, np.zeros((0, 3))).shape == (0, 2)


def test_the_jacobian_keeps_any_leading_shape():
    dist = CAMERAS["strong"].dist
    xy = np.random.default_rng(8).uniform(-0.4, 0.4, size=(3, 4, 2))
    J = distortion_jacobian(dist, xy)
    assert J.shape == (3, 4, 2, 2)
    np.testing.assert_allclose(J.reshape(-1, 2, 2), distortion_jacobian(dist, xy.reshape(-1, 2)))
    assert distortion_jacobian(dist, xy[0, 0]).shape == (2, 2)


def test_a_point_in_the_cameras_plane_has_no_pixel_even_without_distortion():
    q = project_points(CAMERAS["pinhole"], [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 0.0], [1.0, 1.0, -2.0]])
    assert np.isnan(q).all()


def test_a_pincushion_lens_far_out_keeps_its_inverse_when_newton_runs_every_step():
    """tol = 0 never stops early: the last step's det J decides, and here it is positive (12.98)."""
    dist = (0.5, 0.0, 0.0, 0.0, 0.0)
    xy_d = distort_normalized(dist, [[1.2, 1.2]])
    np.testing.assert_allclose(undistort_normalized(dist, xy_d, tol=0.0), [[1.2, 1.2]], atol=1e-12)
    assert np.linalg.det(distortion_jacobian(dist, [1.2, 1.2])) == pytest.approx(12.98, abs=0.01)
