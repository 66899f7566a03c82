"""The intrinsics solver on exact projections with known noise: honest sigmas, model choice, rejection.

The truth cameras have fx != fy, a principal point off the image centre and, but for
``CAM_RADIAL``, decentering (p1, p2). Every expectation is the camera the views were
projected with (or, for a corrupt view, a fit of it with those true intrinsics), never a
value read back from the code under test.
"""

import re

import cv2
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
NOISE_PX = 0.05


def views_for(camera, n, rng, noise_px=NOISE_PX, bad=(), bow_m=None, noisier=None):
    """``n`` views of the 9x6 checkerboard projected with ``camera``, corner noise ``noise_px``.

    ``bad``: indices of views gone wrong (every corner 1.5 px off at random);
    ``bow_m``: {index: bow} boards bowed by that much at the centre (written as flat);
    ``noisier``: {index: noise px} views noisier than the rest but not wrong.
    """
    bow_m, noisier = bow_m or {}, noisier or {}
    rig = Rig(camera)
    out = []
    half = np.ptp(GEO.corners_m[:, :2], axis=0) / 2
    centre = GEO.corners_m[:, :2].min(axis=0) + half
    for i, cv in enumerate(session_views(rig, GEO, "intrinsics", n, rng, partial_fraction=0.0)):
        p_board = GEO.corners_m.copy()
        if i in bow_m:  # a paraboloid bulge along the board normal, zero at the outer corners
            r2 = (((p_board[:, :2] - centre) / half) ** 2).sum(axis=1) / 2
            p_board[:, 2] -= bow_m[i] * (1 - r2)
        p = p_board @ cv.pose.R_cam_board.T + cv.pose.t_cam_board_m
        q = project_points(camera, p)
        w, h = camera.image_size_px
        ok = (q[:, 0] > 0) & (q[:, 0] < w - 1) & (q[:, 1] > 0) & (q[:, 1] < h - 1)
        q = q + rng.normal(0, noisier.get(i, noise_px), q.shape)
        if i in bad:
            q[ok] += rng.normal(0, 1.5, (ok.sum(), 2))  # a view gone wrong
        if ok.sum() >= 12:
            out.append(View(f"v{i}", GEO.corner_ids[ok], GEO.corners_m[ok], q[ok]))
    return out


#: fx != fy, principal point (652.3, 349.8) off the centre (639.5, 359.5), decentering shown by the data
CAM = CameraModel((1280, 720), 2950.0, 2962.0, 652.3, 349.8, (-0.08, 0.25, 2.0e-3, -1.5e-3, 0.0))
#: the same without decentering: the simplest model (k1k2) is the right one
CAM_RADIAL = CameraModel((1280, 720), 2950.0, 2962.0, 652.3, 349.8, (-0.08, 0.25, 0.0, 0.0, 0.0))
K_NAMES = ("k1", "k2", "p1", "p2", "k3")


def _z(sol, cam, names):
    """(estimate - truth) / reported sigma for each parameter in ``names``."""
    c = sol.camera
    value = {"fx": c.fx, "fy": c.fy, "cx": c.cx, "cy": c.cy, **dict(zip(K_NAMES, c.dist))}
    truth = {"fx": cam.fx, "fy": cam.fy, "cx": cam.cx, "cy": cam.cy, **dict(zip(K_NAMES, cam.dist))}
    return np.array([(value[n] - truth[n]) / sol.std[n] for n in names])


MC_NAMES = ("fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2")


def test_reported_sigmas_match_the_monte_carlo_spread():
    """The reported sigma is the spread of the estimate about the truth, from both sides.

    48 draws of corner noise on the same poses; z = (estimate - truth) / reported sigma.
    Within a draw the parameters pair up (fx~fy, cx~p2, cy~p1, k1~k2: |r| ~ 0.9), so
    the 8 x 48 z values hold about 4 x 48 = 192 independent ones: their RMS has a
    relative standard error of about 1 / sqrt(2 * 192) = 5 %. An honest sigma gives
    1.00 (1.03 over 120 draws); [0.82, 1.22] is about 3.5 standard errors either side,
    and sigmas inflated by 40 % (0.73) or doubled (0.5), or deflated by 30 % (1.43), fall
    out. Per parameter (48 draws, standard error 10 %) the ratio must lie in [0.65, 1.5]:
    a doubled or halved sigma of any one of them fails.
    """
    z = np.array([_z(solve(_noisy(np.random.default_rng(100 + trial)), CAM.image_size_px, "k1k2p1p2"), CAM,
                     MC_NAMES) for trial in range(48)])
    pooled = float(np.sqrt((z**2).mean()))
    assert 0.82 < pooled < 1.22, pooled
    per = np.sqrt((z**2).mean(axis=0))
    assert ((0.65 < per) & (per < 1.5)).all(), dict(zip(MC_NAMES, per.round(2)))


_BASE = None


def _noisy(rng):
    """The same poses every trial (as in a re-rendered session), new corner noise."""
    global _BASE
    if _BASE is None:
        _BASE = views_for(CAM, 16, np.random.default_rng(7), noise_px=0.0)
    return [View(v.name, v.ids, v.p_board, v.q_px + rng.normal(0, NOISE_PX, v.q_px.shape)) for v in _BASE]


def test_recovers_truth_with_decentering_and_unequal_focal_lengths():
    views = views_for(CAM, 16, np.random.default_rng(1))
    res = calibrate(views, CAM.image_size_px)
    assert res.solution.model == "k1k2p1p2"  # k3 is zero in the truth, p1 p2 are not
    assert res.views_rejected == [] and res.corners_rejected == 0
    z = _z(res.solution, CAM, ("fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2"))
    assert (abs(z) < 4).all(), z
    c = res.solution.camera
    assert abs(c.fx / CAM.fx - 1) < 2e-3
    assert abs((c.fy - c.fx) - (CAM.fy - CAM.fx)) < 1.5  # the aspect ratio is known far better than fx alone
    # the reprojection RMS of a right model is the corner noise: sqrt(2) sigma per corner, less the fitted dof
    assert 0.9 * NOISE_PX * np.sqrt(2) < res.solution.rms_px < 1.05 * NOISE_PX * np.sqrt(2)


def test_chooses_the_simplest_model_the_data_allow():
    views = views_for(CAM_RADIAL, 16, np.random.default_rng(1))
    res = calibrate(views, CAM_RADIAL.image_size_px)
    assert res.solution.model == "k1k2"
    assert set(res.model_scores) >= {"k1k2", "k1k2p1p2k3", "rational"}
    assert res.model_scores["k1k2"] <= min(res.model_scores.values()) * 1.02
    z = _z(res.solution, CAM_RADIAL, ("fx", "fy", "cx", "cy", "k1", "k2"))
    assert (abs(z) < 4).all(), z


def test_decentering_is_kept_when_the_data_show_it():
    views = views_for(CAM, 16, np.random.default_rng(2))
    res = calibrate(views, CAM.image_size_px)
    assert "p1p2" in res.solution.model
    # what fixing them blindly would have done: the RMS hardly changes, the principal
    # point moves by pixels, and the reported sigma does not warn of it
    blind = solve(res_views(views, res), CAM.image_size_px, "k1k2")
    assert abs(blind.rms_px - res.solution.rms_px) < 0.01
    assert abs(blind.camera.cx - CAM.cx) > 3.0 and abs(blind.camera.cx - CAM.cx) > 4 * blind.std["cx"]
    c, s = res.solution.camera, res.solution.std
    assert abs(c.cx - CAM.cx) < 3 * s["cx"] and abs(c.cy - CAM.cy) < 3 * s["cy"]  # honest


def res_views(views, res):
    return [v for v in views if v.name in res.views_used]


def _move_corners(views, moved, magnitude_px, rng):
    """Move ``moved[name]`` corners of those views by ``magnitude_px`` in random directions."""
    out = []
    for v in views:
        k = moved.get(v.name, 0)
        q = v.q_px.copy()
        if k:
            idx = rng.choice(len(q), k, replace=False)
            angle = rng.uniform(0, 2 * np.pi, k)
            q[idx] += magnitude_px * np.stack([np.cos(angle), np.sin(angle)], axis=-1)
        out.append(View(v.name, v.ids, v.p_board, q))
    return out


def test_outlier_corners_are_dropped_and_their_views_kept():
    views = views_for(CAM, 16, np.random.default_rng(1))
    moved = {"v2": 2, "v5": 1, "v9": 2, "v13": 1}  # 2 px is 40 sigma of the corner noise
    bad = _move_corners(views, moved, 2.0, np.random.default_rng(99))
    res = calibrate(bad, CAM.image_size_px)
    assert res.corners_rejected == sum(moved.values())
    assert res.views_rejected == [] and sorted(res.views_used) == sorted(v.name for v in views)
    n_in = {v.name: len(v.ids) for v in views}
    n_kept = dict(zip(res.views_used, (len(r) for r in res.solution.residuals)))
    assert n_kept == {name: n_in[name] - moved.get(name, 0) for name in n_in}
    z = _z(res.solution, CAM, ("fx", "fy", "cx", "cy", "p1", "p2"))
    assert (abs(z) < 4).all(), z
    assert res.solution.rms_px < 1.05 * NOISE_PX * np.sqrt(2)  # nothing of the 2 px is left in


@pytest.mark.xfail(strict=True, raises=AssertionError, reason="a corner far off (a neighbouring feature) pulls its view's pose so that "
                   "more than 10 % of the view's corners exceed the threshold: the whole view is rejected as bad "
                   "instead of the one corner (calib/intrinsics.py calibrate, corner pass)")
def test_a_corner_far_off_costs_that_corner_not_its_view():
    views = views_for(CAM, 16, np.random.default_rng(1))
    bad = _move_corners(views, {"v5": 1}, 8.0, np.random.default_rng(99))
    res = calibrate(bad, CAM.image_size_px)
    assert res.views_rejected == [] and res.corners_rejected == 1


_REASON = re.compile(r"view RMS ([\d.]+) px \(([\d.]+) x the median ([\d.]+) px\), (\d+)% of its corners off by "
                     r"more than ([\d.]+) px: a bowed board, motion or rolling shutter\?")


def _rms_with_true_intrinsics(cam, v):
    """A view's RMS fitted alone (its pose only) with the intrinsics it was projected with."""
    ok, r, t = cv2.solvePnP(v.p_board, v.q_px, cam.K, cam.dist_array)
    assert ok
    R, _ = cv2.Rodrigues(r)
    e = v.q_px - project_points(cam, v.p_board @ R.T + t.ravel())
    return float(np.sqrt((e**2).sum(axis=1).mean()))


def test_outlier_views_are_rejected_with_reasons():
    # v3 and v11 gone wrong, v7 a board bowed by 12 mm; v5 twice as noisy as the rest, still fine
    views = views_for(CAM, 16, np.random.default_rng(3), bad=(3, 11), bow_m={7: 0.012}, noisier={5: 2 * NOISE_PX})
    assert len(views) == 16
    res = calibrate(views, CAM.image_size_px)
    assert sorted(r["view"] for r in res.views_rejected) == ["v11", "v3", "v7"]
    assert sorted(res.views_used) == sorted(f"v{i}" for i in range(16) if i not in (3, 7, 11))
    # a view wrong all over goes as a view, not corner by corner; v5's corners are 3 of its own sigmas
    # at the 0.3 px threshold (5 of the session's): it may lose its worst one, no other view any
    n_in = {v.name: len(v.ids) for v in views}
    lost = {n: n_in[n] - len(r) for n, r in zip(res.views_used, res.solution.residuals) if n_in[n] != len(r)}
    assert res.corners_rejected == sum(lost.values()) and res.corners_rejected in (0, 1) and set(lost) <= {"v5"}, lost
    by_name = {v.name: v for v in views}
    for r in res.views_rejected:
        m = _REASON.fullmatch(r["reason"])
        assert m, r["reason"]
        rms, ratio, median, share, thr = map(float, m.groups())
        truth_rms = _rms_with_true_intrinsics(CAM, by_name[r["view"]])
        assert abs(rms / truth_rms - 1) < 0.1, (r, truth_rms)
        assert abs(median / (NOISE_PX * np.sqrt(2)) - 1) < 0.15  # the median view is a good one
        assert abs(ratio / (rms / median) - 1) < 0.03 and ratio > 2.5  # printed to 3 decimals
        assert share > 10 and 0.3 <= thr < 0.5
    z = _z(res.solution, CAM, ("fx", "fy", "cx", "cy"))
    assert (abs(z) < 4).all(), z


def test_too_few_views_is_a_clear_error():
    with pytest.raises(ValueError, match="need at least 4 usable views, got 2"):
        calibrate(views_for(CAM, 2, np.random.default_rng(4)), CAM.image_size_px)


def test_the_initial_camera_is_the_given_focal_length_else_the_boards_else_a_default():
    """The solver's seed (_K0): the lens's focal length when known, used as is; else OpenCV's
    estimate from the boards' homographies, within a few % of the truth for a tilted session; else
    (no views, or a board seen exactly face on, whose homography gives OpenCV an infinite f: a
    noisy face-on board gives a finite, wrong one) 1.2 x the image width.
    The principal point starts at the image centre, (w - 1) / 2 and (h - 1) / 2 in pixel centres."""
    from calib.intrinsics import _K0

    w, h = CAM.image_size_px
    centre = [[0.0, 0.0, (w - 1) / 2], [0.0, 0.0, (h - 1) / 2], [0.0, 0.0, 1.0]]

    def seed(f):
        return np.array(centre) + np.diag([f, f, 0.0])

    views = views_for(CAM, 6, np.random.default_rng(3))
    assert np.array_equal(_K0(CAM.image_size_px, 3100.0, views), seed(3100.0))
    from_boards = _K0(CAM.image_size_px, None, views)
    assert from_boards[0, 0] == from_boards[1, 1] == pytest.approx(np.sqrt(CAM.fx * CAM.fy), rel=0.03)
    assert np.array_equal(from_boards, seed(from_boards[0, 0]))
    assert np.array_equal(_K0((720, 1280), None), np.array([[1536.0, 0, 359.5], [0, 1536.0, 639.5], [0, 0, 1.0]]))
    square = np.array([(0.0, 0.0, 0.0), (0.1, 0.0, 0.0), (0.0, 0.1, 0.0), (0.1, 0.1, 0.0)])
    face_on = [View("face-on", np.arange(4), square, 200.0 + 1000.0 * square[:, :2])]
    assert np.array_equal(_K0(CAM.image_size_px, None, face_on), seed(1.2 * w))


def _checker_off(v, px):
    """Every corner ``px`` off along x, alternating in sign: a pattern no pose takes up."""
    sign = np.where(v.ids % 2 == 0, 1.0, -1.0)[:, None]
    return View(v.name, v.ids, v.p_board, v.q_px + px * sign * np.array([[1.0, 0.0]]))


def test_views_off_by_their_rms_alone_or_their_share_of_corners_alone_are_rejected():
    """v2: every corner 0.22 px off (RMS 1.2 x the view threshold, no corner beyond the corner
    threshold of 0.3 px); v6: 8 of its 54 corners 0.4 px off (15 % beyond it, its RMS within the
    view threshold). Each is held out on one rule alone and rejected; no corner is dropped."""
    noisy = views_for(CAM, 12, np.random.default_rng(1))
    exact = views_for(CAM, 12, np.random.default_rng(1), noise_px=0.0)  # the same poses, no noise
    assert [v.name for v in noisy] == [v.name for v in exact] and len(exact[6].ids) == 54
    views = list(noisy)
    views[2] = _checker_off(exact[2], 0.22)
    some = np.arange(54) % 7 == 0  # 8 corners
    views[6] = View("v6", exact[6].ids, exact[6].p_board, exact[6].q_px + 0.4 * some[:, None] * np.array([[0.6, 0.8]]))
    res = calibrate(views, CAM.image_size_px)
    assert sorted(r["view"] for r in res.views_rejected) == ["v2", "v6"]
    assert sorted(res.views_used) == sorted(v.name for v in noisy if v.name not in ("v2", "v6"))
    assert res.corners_rejected == 0
    share = {r["view"]: int(_REASON.fullmatch(r["reason"]).group(4)) for r in res.views_rejected}
    assert share["v2"] < 10 and share["v6"] == 15


def test_a_view_with_exactly_a_tenth_of_its_corners_off_loses_those_corners_not_the_view():
    """5 of a view's 50 corners 0.6 px off (12 sigmas): at most 10 % of a view's corners off is a few bad
    corners, dropped (all five in one round); the view stays."""
    views = views_for(CAM, 12, np.random.default_rng(1))
    v = views[4]
    q = v.q_px[:50].copy()
    q[::10] += 0.6 * np.array([0.6, 0.8])
    views[4] = View(v.name, v.ids[:50], v.p_board[:50], q)
    res = calibrate(views, CAM.image_size_px)
    assert res.views_rejected == [] and res.corners_rejected == 5
    assert len(res.solution.residuals[res.views_used.index(v.name)]) == 45


def test_rejection_never_leaves_fewer_than_the_minimum_of_views():
    """Four views, one gone wrong: with min_views 4 none can be spared, so it stays (and the verdict
    then fails the session on its reprojection RMS)."""
    from calib.intrinsics import verdict

    views = views_for(CAM, 4, np.random.default_rng(4), bad=(1,))
    assert len(views) == 4
    res = calibrate(views, CAM.image_size_px, model="k1k2p1p2")
    assert sorted(res.views_used) == sorted(v.name for v in views) and res.views_rejected == []
    assert res.solution.rms_px > 0.5
    ok, problems = verdict(res)
    assert ok is False and any(p.startswith("reprojection RMS") for p in problems), problems


def test_a_decentering_term_three_and_a_half_sigmas_from_zero_is_kept():
    """p1 of 1.25e-3: the full model finds it 3.5 of its sigmas from zero (more than the 3 that count
    as shown), though held-out RMS alone cannot tell (a narrow field of view trades it against the
    principal point): the model keeps p1 and p2 rather than the simpler k1k2 that fixes them."""
    from calib.intrinsics import choose_model

    cam = CameraModel((1280, 720), 2950.0, 2962.0, 652.3, 349.8, (-0.08, 0.25, 1.25e-3, 0.0, 0.0))
    views = views_for(cam, 16, np.random.default_rng(9))
    full = solve(views, cam.image_size_px, "k1k2p1p2k3")
    z = np.array(full.camera.dist[2:5]) / np.array([full.std[t] for t in ("p1", "p2", "k3")])
    assert 3.2 < z[0] < 3.8 and (abs(z[1:]) < 3).all(), z
    model, scores = choose_model(views, cam.image_size_px, None)
    assert model == "k1k2p1p2"
    assert "k1k2" not in scores and "k1k2k3" not in scores  # not even scored: they fix a term the data show
