"""The intrinsics solver on exact projections with known noise: honest sigmas, model choice, rejection."""

import numpy as np
import pytest

from calib.camera import CameraModel, project_points
from calib.config.files import load_target
from calib.intrinsics import View, calibrate, solve
from calib.targets import target_geometry
from conftest import SHIPPED_FLEET
from sim.calibration import session_views
from sim.rig import Rig

GEO = target_geometry(load_target(SHIPPED_FLEET / "targets" / "checkerboard-9x6.yaml").model)


def views_for(camera, n, rng, noise_px=0.05, outliers=0):
    rig = Rig(camera)
    out = []
    for i, cv in enumerate(session_views(rig, GEO, "intrinsics", n, rng, partial_fraction=0.0)):
        p = GEO.corners_m @ cv.pose.R_cam_board.T + cv.pose.t_cam_board_m
        q = project_points(camera, p)
        w, h = camera.image_size_px
        ok = (q[:, 0] > 0) & (q[:, 0] < w - 1) & (q[:, 1] > 0) & (q[:, 1] < h - 1)
        q = q + rng.normal(0, noise_px, q.shape)
        if i < outliers:
            q[ok] += rng.normal(0, 1.5, (ok.sum(), 2))  # a view gone wrong
        if ok.sum() >= 12:
            out.append(View(f"v{i}", GEO.corner_ids[ok], GEO.corners_m[ok], q[ok]))
    return out


CAM = CameraModel((1280, 720), 2950.0, 2950.0, 641.0, 357.0, (-0.08, 0.25, 0.0, 0.0, 0.0))


def test_reported_sigmas_match_the_monte_carlo_spread():
    fx, cx, cy, sfx, scx, scy = [], [], [], [], [], []
    for trial in range(16):
        rng = np.random.default_rng(100 + trial)
        sol = solve(_noisy(rng), CAM.image_size_px, "k1k2")
        fx.append(sol.camera.fx), cx.append(sol.camera.cx), cy.append(sol.camera.cy)
        sfx.append(sol.std["fx"]), scx.append(sol.std["cx"]), scy.append(sol.std["cy"])
    for emp, rep in ((np.std(fx), np.median(sfx)), (np.std(cx), np.median(scx)), (np.std(cy), np.median(scy))):
        assert 1 / 1.8 < emp / rep < 1.8, (emp, rep)


_BASE = None


def _noisy(rng):
    """The same poses every trial (as in a re-rendered session), new corner noise."""
    global _BASE
    if _BASE is None:
        _BASE = views_for(CAM, 16, np.random.default_rng(7), noise_px=0.0)
    return [View(v.name, v.ids, v.p_board, v.q_px + rng.normal(0, 0.05, v.q_px.shape)) for v in _BASE]


def test_recovers_truth_and_chooses_the_simplest_model():
    views = views_for(CAM, 16, np.random.default_rng(1))
    res = calibrate(views, CAM.image_size_px)
    c = res.solution.camera
    s = res.solution.std
    assert res.solution.model == "k1k2"
    assert abs(c.fx - CAM.fx) < 4 * s["fx"] and abs(c.cx - CAM.cx) < 4 * s["cx"] and abs(c.cy - CAM.cy) < 4 * s["cy"]
    assert abs(c.fx / CAM.fx - 1) < 2e-3


def test_decentering_is_kept_when_the_data_show_it():
    cam = CameraModel((1280, 720), 2950.0, 2950.0, 641.0, 357.0, (-0.08, 0.25, 1.5e-3, -1e-3, 0.0))
    views = views_for(cam, 16, np.random.default_rng(2))
    res = calibrate(views, cam.image_size_px)
    assert "p1p2" in res.solution.model
    # what fixing them blindly would have done: the RMS hardly changes, the principal
    # point moves by pixels, and the reported sigma does not warn of it
    blind = solve(res_views(views, res), cam.image_size_px, "k1k2")
    assert abs(blind.rms_px - res.solution.rms_px) < 0.01
    assert abs(blind.camera.cx - cam.cx) > 3.0 and abs(blind.camera.cx - cam.cx) > 4 * blind.std["cx"]
    c, s = res.solution.camera, res.solution.std
    assert abs(c.cx - cam.cx) < 3 * s["cx"] and abs(c.cy - cam.cy) < 3 * s["cy"]  # honest


def res_views(views, res):
    return [v for v in views if v.name in res.views_used]


def test_outlier_views_are_rejected_with_reasons():
    views = views_for(CAM, 16, np.random.default_rng(3), outliers=2)
    res = calibrate(views, CAM.image_size_px)
    assert {r["view"] for r in res.views_rejected} == {"v0", "v1"}
    assert all("x the median" in r["reason"] for r in res.views_rejected)
    assert abs(res.solution.camera.fx - CAM.fx) < 4 * res.solution.std["fx"]


def test_too_few_views_is_a_clear_error():
    with pytest.raises(ValueError, match="need at least 4 usable views, got 2"):
        calibrate(views_for(CAM, 2, np.random.default_rng(4)), CAM.image_size_px)
