"""The pitch solver (calib.pitch) on views made by projecting a plumb or level board.

The views are built here from the truth (a board hung plumb, turned about the vertical,
projected through a camera with fx != fy, an off-centre principal point and tangential
distortion, pitched and rolled), so every expected value is the truth itself, not a
figure copied from the solver's output.
"""

import numpy as np
import pytest

from calib.camera import CameraModel, project_points
from calib.covariance import ParameterCovariance
from calib.intrinsics import View
from calib.level import R_level_cam
from calib.pitch import gravity_from_pose, measure_pitch

CAM = CameraModel((1280, 720), 2950.0, 2962.0, 652.3, 347.1, (-0.08, 0.25, 1.2e-3, -8e-4, 0.0))
GRID = np.array([(i * 0.06, j * 0.06, 0.0) for j in range(6) for i in range(9)])  # board x right, y down


def _Ry(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def _Rx(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def _views(pitch_deg, roll_deg, n=8, noise_px=0.08, seed=0, board="plumb", off_plumb_deg=None, cam=CAM,
           yaw_deg=None, upside_down=(), grid=GRID):
    """n views of a board whose y axis (plumb) or normal (level) is gravity, at 3-4.5 m.

    off_plumb_deg: {view index: degrees the board hangs off plumb, tilting towards the camera};
    yaw_deg: every board turned by this much about the vertical (random within +-35 deg if None);
    upside_down: indices of views whose board hangs upside down (turned 180 deg in its plane).
    """
    rng = np.random.default_rng(seed)
    R_lc = R_level_cam(np.radians(pitch_deg), np.radians(roll_deg))
    views = []
    for k in range(n):
        yaw = np.radians(rng.uniform(-35, 35) if yaw_deg is None else yaw_deg)
        if board == "plumb":
            R_lb = _Ry(yaw)  # board y = level Y (down), board normal turned about the vertical
        else:  # level: board x, y on the ground plane, its normal down
            R_lb = _Ry(yaw) @ np.array([[1.0, 0, 0], [0, 0, 1.0], [0, -1.0, 0]])
        if k in upside_down:
            R_lb = R_lb @ np.diag([-1.0, -1.0, 1.0])
        tilt = (off_plumb_deg or {}).get(k)
        if tilt is not None:
            R_lb = _Rx(np.radians(tilt)) @ R_lb
        centre_level = np.array([rng.uniform(-0.4, 0.4), rng.uniform(0.1, 0.6), rng.uniform(3.0, 4.5)])
        p_level = (grid - grid.mean(0)) @ R_lb.T + centre_level
        p_cam = p_level @ R_lc  # R_lc.T @ p for each row
        q = project_points(cam, p_cam) + rng.normal(0, noise_px, (len(grid), 2))
        views.append(View(f"v{k}", np.arange(len(grid)), grid.copy(), q))
    return views


@pytest.mark.parametrize("pitch_deg, roll_deg", [(8.0, 0.35), (8.0, -0.6), (5.0, 1.2)])
def test_pitch_and_roll_with_their_signs(pitch_deg, roll_deg):
    res = measure_pitch(_views(pitch_deg, roll_deg), CAM, "plumb")
    assert res.pitch_deg == pytest.approx(pitch_deg, abs=0.01)
    assert res.roll_deg == pytest.approx(roll_deg, abs=0.01)
    assert res.views_rejected == []


def test_level_board_with_roll():
    res = measure_pitch(_views(8.0, 0.5, board="level", noise_px=0.05), CAM, "level")
    assert res.pitch_deg == pytest.approx(8.0, abs=0.02) and res.roll_deg == pytest.approx(0.5, abs=0.02)


def test_a_board_hung_off_plumb_is_rejected_and_does_not_bias_the_pitch():
    views = _views(8.0, 0.35, n=9, off_plumb_deg={3: 4.0})
    res = measure_pitch(views, CAM, "plumb")
    assert [r["view"] for r in res.views_rejected] == ["v3"]
    assert "v3" not in res.views_used and len(res.views_used) == 8
    # kept, the 4-degree view would pull the joint pitch by about 4/9 deg
    assert res.pitch_deg == pytest.approx(8.0, abs=0.01)
    per_view = {p["view"]: p["pitch_deg"] for p in res.per_view}
    assert abs(per_view["v3"] - 8.0) > 3.0 and abs(per_view["v0"] - 8.0) < 0.1


def test_the_principal_points_uncertainty_enters_the_pitch_sigma():
    """Second method: move cy by its sigma and watch the pitch move; the joint covariance says so."""
    views = _views(8.0, 0.35)
    s_cy = 2.0
    base = measure_pitch(views, CAM, "plumb")
    with_cy = measure_pitch(views, CAM, "plumb", intrinsics_cov=ParameterCovariance(("cy",), np.array([[s_cy**2]])))
    moved_cam = CameraModel(CAM.image_size_px, CAM.fx, CAM.fy, CAM.cx, CAM.cy + s_cy, CAM.dist)
    moved = measure_pitch(views, moved_cam, "plumb")
    d_pitch = moved.pitch_deg - base.pitch_deg  # what a cy off by one sigma does to the pitch
    assert abs(d_pitch) > 5 * base.pitch_std_deg  # the cy term dominates
    added = np.sqrt(with_cy.pitch_std_deg**2 - base.pitch_std_deg**2)
    assert added == pytest.approx(abs(d_pitch), rel=0.1)
    # the joint covariance: cy and the pitch move together (cy larger: the horizon row held, the pitch larger)
    joint = with_cy.covariance
    assert joint.names == ("cy", "pitch", "roll")
    cov_cy_pitch = joint.matrix[0, 1]
    assert cov_cy_pitch == pytest.approx(np.radians(d_pitch) * s_cy, rel=0.1)
    assert joint.correlation[0, 1] > 0.95
    assert with_cy.roll_std_deg == pytest.approx(base.roll_std_deg, rel=0.02)  # cy barely moves the roll


def test_reported_sigmas_match_the_spread_over_sessions():
    """Monte Carlo: 40 sessions of fresh noise; the reported sigmas are the spread, within bounds both sides."""
    errs_p, errs_r, sp, sr = [], [], [], []
    for seed in range(40):
        res = measure_pitch(_views(8.0, 0.35, n=4, seed=seed, noise_px=0.3), CAM, "plumb")
        errs_p.append(res.pitch_deg - 8.0)
        errs_r.append(res.roll_deg - 0.35)
        sp.append(res.pitch_std_deg)
        sr.append(res.roll_std_deg)
    # 40 draws: the sample spread is within about +-25 % of the truth at 95 %
    assert 0.7 < np.std(errs_p) / np.median(sp) < 1.4
    assert 0.7 < np.std(errs_r) / np.median(sr) < 1.4
    assert abs(np.mean(errs_p)) < 3 * np.median(sp) / np.sqrt(40)


@pytest.mark.parametrize("yaw_deg", [0.0, 20.0])
def test_sigmas_of_a_small_board_count_its_few_degrees_of_freedom(yaw_deg):
    """One view of a 3 x 2 board: 12 residuals for 6 unknowns, so the residuals' variance must be
    divided by 6, not 12 or 18, and the roll's own variance (not its covariance with the board's yaw,
    which is large for a board facing the camera) taken. Monte Carlo over 100 draws of fresh noise:
    the RMS reported sigma is the spread within +-20 % (sampling error about 7 %, and a 6-point view is
    slightly non-linear)."""
    grid = np.array([(i * 0.2, j * 0.2, 0.0) for j in range(2) for i in range(3)])
    errs_p, errs_r, sp, sr = [], [], [], []
    for seed in range(100):
        res = measure_pitch(_views(8.0, 0.35, n=1, seed=seed, noise_px=0.1, yaw_deg=yaw_deg, grid=grid), CAM, "plumb")
        errs_p.append(res.pitch_deg - 8.0)
        errs_r.append(res.roll_deg - 0.35)
        sp.append(res.pitch_std_deg)
        sr.append(res.roll_std_deg)
    rms = lambda x: float(np.sqrt(np.mean(np.square(x))))  # noqa: E731
    assert 0.8 < np.std(errs_p) / rms(sp) < 1.25
    assert 0.8 < np.std(errs_r) / rms(sr) < 1.25


def test_horizon_row_is_where_a_far_level_point_projects():
    res = measure_pitch(_views(8.0, 0.0, noise_px=0.02), CAM, "plumb")
    far_cam = R_level_cam(np.radians(res.pitch_deg), 0.0).T @ np.array([0.0, 0.0, 1e6])
    ideal = CameraModel(CAM.image_size_px, CAM.fx, CAM.fy, CAM.cx, CAM.cy)
    assert res.horizon_row_px == pytest.approx(float(project_points(ideal, far_cam)[1]), abs=0.01)


def test_gravity_from_pose_sign_and_axis():
    R = np.eye(3)
    assert np.allclose(gravity_from_pose(R, "plumb"), [0, 1, 0])
    assert np.allclose(gravity_from_pose(-R, "plumb"), [0, 1, 0])  # a board upside down
    R_level = np.array([[1.0, 0, 0], [0, 0, 1.0], [0, -1.0, 0]])  # its normal (z) points down the image
    assert np.allclose(gravity_from_pose(R_level, "level"), [0, 1, 0])


def test_unknown_board_and_no_views_are_refused():
    with pytest.raises(ValueError, match=r"^board: must be one of plumb, level, got 'tilted'$"):
        measure_pitch(_views(8.0, 0.0, n=2), CAM, "tilted")
    with pytest.raises(ValueError, match=r"^views: no board pose could be solved$"):
        measure_pitch([], CAM, "plumb")


def test_each_views_own_pitch_and_roll_are_reported():
    res = measure_pitch(_views(8.0, 0.6), CAM, "plumb")
    assert len(res.per_view) == 8
    for p in res.per_view:
        # one telephoto view sees its board's tilt poorly: a few hundredths of a degree
        assert p["pitch_deg"] == pytest.approx(8.0, abs=0.1) and p["roll_deg"] == pytest.approx(0.6, abs=0.1)


def test_without_the_intrinsics_covariance_the_pitch_sigma_is_the_fits_alone():
    views = _views(8.0, 0.35)
    alone = measure_pitch(views, CAM, "plumb")
    zero = measure_pitch(views, CAM, "plumb", intrinsics_cov=ParameterCovariance(("cy",), np.zeros((1, 1))))
    assert alone.covariance is None and alone.pitch_std_deg == pytest.approx(zero.pitch_std_deg, rel=1e-12)


def test_a_board_hung_upside_down_is_one_more_plumb_board():
    res = measure_pitch(_views(8.0, 0.35, upside_down=(2, 5)), CAM, "plumb")
    assert res.views_rejected == []
    assert res.pitch_deg == pytest.approx(8.0, abs=0.01) and res.roll_deg == pytest.approx(0.35, abs=0.01)


def test_views_beyond_five_robust_sigmas_of_the_others_are_dropped():
    """Boards hung within +-0.3 deg of plumb, one 1.45 deg off: median 0.05, MAD 1.4826 x 0.175,
    so the cut is 5 x 0.259 = 1.30 deg from the median (a 6-sigma cut, 1.56, or a 1.5 deg floor
    would keep it)."""
    tilts = [-0.3, -0.2, -0.15, -0.1, 0.0, 0.1, 0.15, 0.2, 0.3, 1.45]
    views = _views(8.0, 0.0, n=10, yaw_deg=20.0, noise_px=0.02, off_plumb_deg=dict(enumerate(tilts)))
    res = measure_pitch(views, CAM, "plumb")
    assert [r["view"] for r in res.views_rejected] == ["v9"]
    dev = sorted(abs(p["pitch_deg"] - 8.0) for p in res.per_view)
    assert dev[-1] == pytest.approx(1.45, abs=0.02)  # each board's tilt is its own pitch's error
    # 1.2 deg off is inside the cut (1.15 from the median against 1.30): kept
    kept = _views(8.0, 0.0, n=10, yaw_deg=20.0, noise_px=0.02, off_plumb_deg=dict(enumerate(tilts[:-1] + [1.2])))
    assert measure_pitch(kept, CAM, "plumb").views_rejected == []


def test_a_view_whose_corners_give_no_pose_is_rejected_with_its_reason_not_a_crash():
    views = _views(8.0, 0.3)
    v = views[0]
    line = View("one-row", v.ids[:4], v.p_board[:4], v.q_px[:4])  # four corners of one row: no plane
    res = measure_pitch([line] + views, CAM, "plumb")
    assert res.views_rejected == [{"view": "one-row",
                                   "reason": "no board pose could be solved from its corners (degenerate)"}]
    assert res.pitch_deg == pytest.approx(8.0, abs=0.01) and len(res.views_used) == 8
    with pytest.raises(ValueError, match=r"^views: no board pose could be solved$"):
        measure_pitch([line], CAM, "plumb")


def test_a_rejected_views_reason_gives_its_own_pitch_and_roll():
    views = _views(8.0, 0.35, n=9, off_plumb_deg={3: 4.0})
    (r,) = measure_pitch(views, CAM, "plumb").views_rejected
    own = next(p for p in measure_pitch(views, CAM, "plumb").per_view if p["view"] == "v3")
    assert r == {"view": "v3", "reason": f"alone it gives pitch {own['pitch_deg']:.2f} / roll {own['roll_deg']:.2f} deg, "
                                         "far from the other views"}


def test_an_upside_down_board_seen_by_a_camera_pitched_up():
    """The flip test reads the board's y axis' vertical component, which is the camera's, not its depth."""
    res = measure_pitch(_views(-3.0, 0.2, upside_down=(1, 4)), CAM, "plumb")
    assert res.views_rejected == []
    assert res.pitch_deg == pytest.approx(-3.0, abs=0.01) and res.roll_deg == pytest.approx(0.2, abs=0.01)


def test_a_principal_point_sigma_under_a_pixel_enters_the_pitch_sigma_too():
    views = _views(8.0, 0.35)
    base = measure_pitch(views, CAM, "plumb")
    with_cy = measure_pitch(views, CAM, "plumb", intrinsics_cov=ParameterCovariance(("cy",), np.array([[0.25]])))
    moved = measure_pitch(views, CameraModel(CAM.image_size_px, CAM.fx, CAM.fy, CAM.cx, CAM.cy + 0.5, CAM.dist), "plumb")
    added = np.sqrt(with_cy.pitch_std_deg**2 - base.pitch_std_deg**2)
    assert added == pytest.approx(abs(moved.pitch_deg - base.pitch_deg), rel=0.1)
