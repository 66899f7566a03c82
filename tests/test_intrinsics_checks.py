"""The checks on an intrinsics calibration: split-half cross-validation, verdict(), coverage.

Sessions are exact projections (tests/test_intrinsics.py ``views_for``) whose truth is
known; a session whose two halves come from two different cameras must fail the verdict
on the split-half check, a clean one must pass. ``verdict`` is also driven with hand-built
results at the edges of each of its rules.
"""

import dataclasses
import re

import cv2
import numpy as np
import pytest

from calib.camera import CameraModel, project_points
from calib.intrinsics import CalibrationResult, Solution, View, calibrate, coverage, split_half, verdict
from test_intrinsics import _REASON, CAM, NOISE_PX, views_for

#: CAM with a focal length 2 % longer: what the odd views of a session mixing two cameras see
CAM_LONG = dataclasses.replace(CAM, fx=CAM.fx * 1.02, fy=CAM.fy * 1.02)
_SPLIT = re.compile(r"(fx|fy|cx|cy) differs by ([\d.]+) px between the two halves of the session, more than 3 x its "
                    r"expected spread \(([\d.]+) px\): add views \(more tilt, the whole image\)")


@pytest.fixture(scope="module")
def clean():
    return calibrate(views_for(CAM, 16, np.random.default_rng(1)), CAM.image_size_px)


@pytest.fixture(scope="module")
def mixed():
    """Even views from CAM, odd views from CAM_LONG (a zoom knocked half-way through the session)."""
    a = views_for(CAM, 8, np.random.default_rng(11))
    b = views_for(CAM_LONG, 8, np.random.default_rng(12))
    views = [v for va, vb in zip(a, b) for v in (va, dataclasses.replace(vb, name="long-" + vb.name))]
    return calibrate(views, CAM.image_size_px)


def _half_sigma(res, name):
    """Expected spread of one half's estimate: sqrt(2) x the full session's sigma (half the views)."""
    return np.sqrt(2) * res.solution.std[name]


def test_split_half_recovers_each_halfs_own_camera(mixed):
    # focal length trades against distance: the whole session fits as well as a clean one
    assert mixed.views_rejected == [] and mixed.corners_rejected == 0
    assert mixed.solution.rms_px < 1.05 * NOISE_PX * np.sqrt(2)
    sh = mixed.split_half
    assert sh["available"] is True
    for name in ("fx", "fy"):
        got = sh[f"{name}_px"]
        for value, truth in zip(got, (getattr(CAM, name), getattr(CAM_LONG, name))):
            assert abs(value - truth) < 4 * _half_sigma(mixed, name), (name, got)


def test_halves_that_disagree_fail_the_verdict_on_the_split_half_check(mixed):
    ok, messages = verdict(mixed)
    assert ok is False
    problems = {m.group(1): m for m in map(_SPLIT.fullmatch, messages) if m}
    assert set(problems) == {"fx", "fy"}, messages
    for name, m in problems.items():
        a, b = mixed.split_half[f"{name}_px"]
        assert float(m.group(2)) == pytest.approx(abs(a - b), abs=0.005)
        assert float(m.group(2)) == pytest.approx(0.02 * getattr(CAM, name), rel=0.25)  # the 2 % zoom, from the truth
        assert float(m.group(3)) == pytest.approx(3 * 2 * mixed.solution.std[name], abs=0.005)
    assert not any("reprojection RMS" in m for m in messages)  # the split half is what sees it


def test_a_clean_session_passes_the_verdict(clean):
    ok, messages = verdict(clean)
    assert ok is True, messages
    assert not any(_SPLIT.fullmatch(m) for m in messages)
    assert clean.warnings == [] and clean.coverage["covered_fraction"] > 0.6 and clean.coverage["tilt_deg_max"] > 20
    sh = clean.split_half
    for name in ("fx", "fy", "cx", "cy"):
        for value in sh[f"{name}_px"]:
            assert abs(value - getattr(CAM, name)) < 4 * _half_sigma(clean, name), (name, sh[f"{name}_px"])


def test_split_half_needs_six_views():
    views = views_for(CAM, 5, np.random.default_rng(5))
    assert len(views) == 5
    assert split_half(views, CAM.image_size_px, "k1k2", None) == {"available": False,
                                                                 "reason": "needs at least 6 views, got 5"}
    res = calibrate(views, CAM.image_size_px, model="k1k2p1p2")
    ok, messages = verdict(res)
    assert ok is False
    assert "no split-half check (needs at least 6 views, got 5): add views" in messages


# ------------------------------------------------- verdict on hand-built results


def _result(*, fx=(2950.0, 2950.0), cx=(640.0, 640.0), std=1.0, rms=0.07, raw=0.5, rot=0.4, warnings=()):
    cam = CameraModel((1280, 720), 2950.0, 2950.0, 640.0, 360.0, (0.0, 0.0, 0.0, 0.0, 0.0))
    sol = Solution(cam, "k1k2", rms, {"fx": std, "fy": std, "cx": std, "cy": std}, [], [], [], [])
    sh = {"available": True, "fx_px": list(fx), "fy_px": [2950.0, 2950.0], "cx_px": list(cx), "cy_px": [360.0, 360.0],
          "raw_px": {"rms": raw, "max": raw}, "after_rotation_px": {"rms": rot, "max": rot}, "rotation_deg": 0.05}
    return CalibrationResult(sol, [], [], 0, {}, sh, {}, list(warnings))


def test_verdict_split_half_limit_is_n_sigma_times_twice_the_sigma():
    # limit = 3 x 2 x 1.5 px = 9 px
    assert verdict(_result(fx=(2950.0, 2958.99), std=1.5)) == (True, [])
    ok, messages = verdict(_result(fx=(2950.0, 2959.01), std=1.5))
    assert ok is False
    assert messages == ["fx differs by 9.01 px between the two halves of the session, more than 3 x its expected "
                        "spread (9.00 px): add views (more tilt, the whole image)"]
    ok, messages = verdict(_result(cx=(641.0, 636.9), std=1.0), n_sigma=2.0)  # limit 4 px
    assert ok is False and messages[0].startswith("cx differs by 4.10 px") and "more than 2 x" in messages[0]
    assert verdict(_result(cx=(641.0, 637.1), std=1.0), n_sigma=2.0)[0] is True


def test_verdict_reprojection_rms_limit():
    assert verdict(_result(rms=0.5)) == (True, [])
    ok, messages = verdict(_result(rms=0.51))
    assert ok is False
    assert messages == ["reprojection RMS 0.51 px is high: check the target file, focus and exposure"]


def test_verdict_notes_and_warnings_do_not_fail_it():
    ok, messages = verdict(_result(raw=1.21, rot=0.5, warnings=("corners cover only 40% of the image",)))
    assert ok is True
    assert messages[0] == "corners cover only 40% of the image"
    assert len(messages) == 2 and messages[1].startswith("the halves differ by 1.21 px RMS as they are but 0.50 px once "
                                                         "a 0.050 deg rotation is removed")
    assert verdict(_result(raw=1.19, rot=0.5)) == (True, [])


def test_verdict_without_a_split_half_fails():
    res = dataclasses.replace(_result(), split_half={"available": False, "reason": "needs at least 6 views, got 4"})
    assert verdict(res) == (False, ["no split-half check (needs at least 6 views, got 4): add views"])


# --------------------------------------------------------------------- coverage


def test_coverage_counts_cells_and_tilts():
    q = np.array([[10.0, 10.0], [170.0, 10.0], [1279.0, 719.0], [1279.0, 719.0]])  # cells (0,0), (0,1), (5,7) twice
    v = View("a", np.arange(4), np.zeros((4, 3)), q)
    rvecs = [cv2.Rodrigues(np.array([[1.0, 0, 0], [0, np.cos(a), -np.sin(a)], [0, np.sin(a), np.cos(a)]]))[0]
             for a in np.radians([30.0, 10.0, 20.0])]
    rvecs.append(np.array([0.0, 0.0, np.radians(40.0)]))  # a turn about the optical axis is no tilt
    cov = coverage([v], (1280, 720), rvecs)
    grid = np.zeros((6, 8), int)
    grid[0, 0] = grid[0, 1] = 1
    grid[5, 7] = 2
    assert cov["corners_per_cell"] == grid.tolist()
    assert cov["covered_fraction"] == pytest.approx(3 / 48)
    assert cov["tilt_deg_max"] == pytest.approx(30.0) and cov["tilt_deg_median"] == pytest.approx(15.0)
    assert cov["cells"] == [8, 6] and all(type(n) is int for row in cov["corners_per_cell"] for n in row)  # JSON counts
    no_poses = coverage([v], (1280, 720))
    assert no_poses["tilt_deg_max"] is None and no_poses["tilt_deg_median"] is None
    assert no_poses["corners_per_cell"] == grid.tolist()


def test_a_session_in_half_the_image_is_warned_about():
    views = []
    for v in views_for(CAM, 12, np.random.default_rng(6)):
        keep = v.q_px[:, 0] < 640  # the left four of the eight columns of cells
        if keep.sum() >= 12:
            views.append(View(v.name, v.ids[keep], v.p_board[keep], v.q_px[keep]))
    res = calibrate(views, CAM.image_size_px, model="k1k2p1p2")
    used = np.concatenate([v.q_px for v in views if v.name in res.views_used])
    cells = {(int(u // 160), int(w // 120)) for u, w in used}
    assert res.coverage["covered_fraction"] == pytest.approx(len(cells) / 48) and len(cells) <= 24
    assert f"corners cover only {len(cells) / 48:.0%} of the image: add views near the borders and corners" in res.warnings
    assert res.warnings[0] in verdict(res)[1]


def test_verdict_limits_below_a_pixel_and_without_a_sigma():
    # a well-determined focal length: 3 x 2 x 0.1 = 0.6 px, so 0.8 px between the halves is too much
    ok, messages = verdict(_result(fx=(2950.0, 2950.8), std=0.1))
    assert ok is False and messages[0].startswith("fx differs by 0.80 px")
    # a parameter without a sigma has no spread: any difference between the halves is one
    res = _result(cx=(640.0, 640.3))
    res.solution.std.pop("cx")
    ok, messages = verdict(res)
    assert ok is False and messages[0].startswith("cx differs by 0.30 px") and "(0.00 px)" in messages[0]


def test_the_rotation_note_in_full():
    _, messages = verdict(_result(raw=1.21, rot=0.5))
    assert messages == ["the halves differ by 1.21 px RMS as they are but 0.50 px once a 0.050 deg rotation is "
                        "removed: the principal point trades against the camera's rotation (narrow field of view); "
                        "measure the pitch with these same intrinsics"]


def test_the_held_out_rms_of_the_right_model_is_the_corner_noise(clean):
    """Views predicted by intrinsics fitted on the other half, each pose fitted alone: what is left
    is the corners' own noise (sqrt(2) x NOISE_PX per corner, less the 6 pose parameters of each
    view's 108 residuals, more for the intrinsics' own error), not a multiple or a fraction of it."""
    s = clean.model_scores
    right = s[clean.solution.model]
    assert 0.9 * NOISE_PX * np.sqrt(2) < right < 1.2 * NOISE_PX * np.sqrt(2), s
    assert all(v >= right / 1.02 for v in s.values())


def test_split_half_compares_the_two_cameras_by_hand():
    """Two halves' cameras given (fits): B's principal point 3 px right of A's, nothing else.
    Through B, A's pixel lands 3 px right everywhere (no distortion): raw RMS and max 3 px; a
    rotation of atan(3 / f) about the vertical axis takes almost all of it away."""
    f = 2950.0
    K_a = np.array([[f, 0.0, 640.0], [0.0, f, 360.0], [0.0, 0.0, 1.0]])
    K_b = K_a.copy()
    K_b[0, 2] += 3.0
    views = [View(f"v{i}", np.arange(1), np.zeros((1, 3)), np.zeros((1, 2))) for i in range(6)]
    sh = split_half(views, (1280, 720), "k1k2", f, fits={("k1k2", 0): (K_a, np.zeros(5)), ("k1k2", 1): (K_b, np.zeros(5))})
    assert sh["available"] is True and sh["cx_px"] == [640.0, 643.0] and sh["fx_px"] == [f, f]
    assert sh["raw_px"] == {"rms": pytest.approx(3.0, abs=1e-9), "max": pytest.approx(3.0, abs=1e-9)}
    assert sh["rotation_deg"] == pytest.approx(np.degrees(np.arctan(3.0 / f)), rel=0.02)
    # what a rotation cannot take: about 3 px x tan^2 of the field angle, 0.19 px at the corners
    assert 0.01 < sh["after_rotation_px"]["rms"] < 0.1 and 0.05 < sh["after_rotation_px"]["max"] < 0.25
    assert split_half(views[:5], (1280, 720), "k1k2", f) == {"available": False, "reason": "needs at least 6 views, got 5"}


def test_verdict_limits_are_met_at_equality():
    """A difference of exactly n_sigma x 2 sigma is within the spread, and a raw RMS of exactly twice
    the rotated one plus 0.2 px needs no note: the rules are 'more than', not 'at least'."""
    assert verdict(_result(fx=(2950.0, 2956.0), std=1.0)) == (True, [])  # limit 3 x 2 x 1 px = 6 px
    assert verdict(_result(raw=1.0, rot=0.4)) == (True, [])  # 2 x 0.4 + 0.2 = 1.0


def test_split_half_of_a_focal_length_change_is_its_scale_across_the_image():
    """Two halves' cameras given: B's focal length 1 % longer, nothing else. A's pixel q lands at
    c + 1.01 (q - c) through B, 1 % of its distance from the principal point: largest at the image
    corner farthest from it, (0, 0), and RMS over a pixel every 40 px from the top-left corner. With
    the principal point at that grid's centre a rotation cannot take any of a scale away: the
    rotation found is nil, what is left is the same."""
    f, c = 2950.0, np.array([620.0, 340.0])
    K_a = np.array([[f, 0.0, c[0]], [0.0, f, c[1]], [0.0, 0.0, 1.0]])
    K_b = np.diag([1.01, 1.01, 1.0]) @ K_a
    K_b[:2, 2] = c
    views = [View(f"v{i}", np.arange(1), np.zeros((1, 3)), np.zeros((1, 2))) for i in range(6)]
    sh = split_half(views, (1280, 720), "k1k2", f, fits={("k1k2", 0): (K_a, np.zeros(5)), ("k1k2", 1): (K_b, np.zeros(5))})
    u, v = np.meshgrid(np.arange(0.0, 1280.0, 40.0), np.arange(0.0, 720.0, 40.0))
    dist = np.hypot(u - c[0], v - c[1])
    assert sh["fx_px"] == [f, 1.01 * f] and sh["fy_px"] == [f, 1.01 * f] and sh["cy_px"] == [340.0, 340.0]
    assert sh["raw_px"]["max"] == pytest.approx(0.01 * np.hypot(*c), rel=1e-9)
    assert sh["raw_px"]["rms"] == pytest.approx(0.01 * np.sqrt(np.mean(dist**2)), rel=1e-9)
    assert sh["rotation_deg"] == pytest.approx(0.0, abs=1e-6)
    assert sh["after_rotation_px"]["rms"] == pytest.approx(sh["raw_px"]["rms"], rel=1e-6)
    assert sh["after_rotation_px"]["max"] == pytest.approx(sh["raw_px"]["max"], rel=1e-6)


def _exact_views(cam, n, seed):
    """Noise-free views of the 9x6 board through ``cam`` (the clean session's poses)."""
    return views_for(cam, n, np.random.default_rng(seed), noise_px=0.0)


def test_a_held_out_view_gets_a_second_chance_against_the_final_intrinsics():
    """_second_chance: each held-out view is fitted alone with the final intrinsics. The view
    threshold is max(2.5 x the median view RMS, median + 0.03 px), the corner threshold max(5 robust
    sigmas, 0.3 px): for this session (0.05 px noise) 0.18 and 0.3 px. A clean view is readmitted; a
    view whose corners are all 0.22 px off (a high-frequency pattern no pose takes up) fails on its
    RMS alone; one with 8 of its 54 corners 0.4 px off (15 %) fails on its share alone; one with 5 of
    its 50 corners 0.5 px off (exactly 10 %) is readmitted: at most 10 % is allowed."""
    from calib.intrinsics import _second_chance, _thresholds, solve

    sol = solve(views_for(CAM, 12, np.random.default_rng(1)), CAM.image_size_px, "k1k2p1p2k3", with_std=False)
    corner_thr, view_thr, med = _thresholds(sol)
    assert corner_thr == 0.3 and 0.15 < view_thr < 0.2 and med == pytest.approx(NOISE_PX * np.sqrt(2), rel=0.15)
    base = _exact_views(CAM, 4, 7)
    clean = dataclasses.replace(base[0], name="clean")
    sign = np.where((clean.ids % 2) == 0, 1.0, -1.0)[:, None]  # alternate corners: a checker pattern
    all_off = View("all-off", base[1].ids, base[1].p_board, base[1].q_px + 0.22 * sign * np.array([[1.0, 0.0]]))
    some = np.zeros(len(base[2].ids), bool)
    some[::7] = True  # 8 of 54 corners
    share_off = View("share-off", base[2].ids, base[2].p_board,
                     base[2].q_px + 0.4 * some[:, None] * np.array([[0.6, 0.8]]))
    keep = np.arange(50)
    q50 = base[3].q_px[keep].copy()
    q50[::10] += 0.5 * np.array([0.6, 0.8])  # 5 of 50, 0.5 px off: still beyond 0.3 px once the pose is fitted
    tenth = View("tenth-off", base[3].ids[keep], base[3].p_board[keep], q50)
    assert len(base[2].ids) == 54 and some.sum() == 8
    readmitted, rejected = _second_chance(sol, [clean, all_off, share_off, tenth])
    assert [v.name for v in readmitted] == ["clean", "tenth-off"]
    assert readmitted[0] is clean and readmitted[1] is tenth
    assert [r["view"] for r in rejected] == ["all-off", "share-off"]
    reasons = {r["view"]: _REASON.fullmatch(r["reason"]) for r in rejected}
    assert all(reasons.values()), rejected
    rms_all, _, _, share_all, thr = map(float, reasons["all-off"].groups())
    assert rms_all > view_thr and share_all < 10 and thr == 0.3
    rms_share, _, _, share_share, _ = map(float, reasons["share-off"].groups())
    assert rms_share < view_thr and share_share == 15


def test_solve_returns_each_views_pose_and_the_models_sigmas():
    """The solution's poses are those its residuals are measured with; the sigmas are of the
    intrinsics and the model's own terms (none asked for: none given)."""
    from calib.intrinsics import solve

    views = views_for(CAM, 6, np.random.default_rng(2))
    for model, names in (("k1k2p1p2k3", ["fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2", "k3"]),
                         ("rational", ["fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2", "k3", "k4", "k5", "k6"])):
        sol = solve(views, CAM.image_size_px, model)
        assert list(sol.std) == names and all(s > 0 for s in sol.std.values())
        assert len(sol.rvecs) == len(sol.tvecs) == len(views)
        for v, r, t, e in zip(views, sol.rvecs, sol.tvecs, sol.residuals):
            R, _ = cv2.Rodrigues(np.asarray(r))
            assert np.allclose(v.q_px - project_points(sol.camera, v.p_board @ R.T + np.ravel(t)), e, atol=1e-9)
    assert solve(views, CAM.image_size_px, "k1k2", with_std=False).std == {}


def test_a_lens_only_the_rational_model_fits_is_given_it():
    """A strongly distorting lens (k3 and the rational k4..k6): every five-term model leaves
    systematic residuals on held-out views, 10 to 50 % above the rational model's; the choice must
    not settle for one of them."""
    from calib.intrinsics import choose_model

    cam = CameraModel((1280, 720), 2950.0, 2962.0, 652.3, 349.8, (-0.3, 0.8, 0.0, 0.0, 1.5, 2.0, 1.0, 3.0))
    model, scores = choose_model(views_for(cam, 16, np.random.default_rng(5)), cam.image_size_px, None)
    assert model == "rational"
    assert all(s > 1.05 * scores["rational"] for m, s in scores.items() if m != "rational"), scores


def test_the_model_scores_are_two_fold_held_out_rms():
    """choose_model's score, recomputed here with OpenCV alone: intrinsics fitted on the even views
    predict the odd ones (each pose fitted alone) and the other way round; the RMS over both folds'
    corners, each corner's error the length of its 2-D residual."""
    from calib.intrinsics import MODELS, choose_model

    views = views_for(CAM, 8, np.random.default_rng(6))
    _, scores = choose_model(views, CAM.image_size_px, None)
    halves = (views[0::2], views[1::2])
    for model in ("k1k2p1p2k3", "rational"):
        flags, n = MODELS[model]
        sq = []
        for h in (0, 1):
            train, test = halves[1 - h], halves[h]
            _, K, dist, _, _ = cv2.calibrateCamera([v.p_board.astype(np.float32) for v in train],
                                                   [v.q_px.astype(np.float32) for v in train], CAM.image_size_px,
                                                   None, None, flags=flags)
            dist = dist.ravel()[:n]
            e2 = []
            for v in test:
                _, r, t = cv2.solvePnP(v.p_board, v.q_px, K, dist)
                proj = cv2.projectPoints(v.p_board, r, t, K, dist)[0].reshape(-1, 2)
                e2.append(((v.q_px - proj) ** 2).sum(axis=1))
            sq.append(np.concatenate(e2).mean())
        assert scores[model] == pytest.approx(np.sqrt(np.mean(sq)), rel=2e-3), model


def _tilted_views(tilts, seed=8):
    """Views of the 9x6 board 6 m away, each tilted from face on by its angle in ``tilts`` (degrees)
    about an axis in the board's plane (a tilt of exactly that), 0.05 px noise."""
    from test_intrinsics import GEO

    rng = np.random.default_rng(seed)
    views = []
    for i, tilt in enumerate(tilts):
        R = cv2.Rodrigues(np.array([np.cos(i), np.sin(i), 0.0]) * np.radians(tilt))[0]
        t = np.array([rng.uniform(-0.05, 0.05), rng.uniform(-0.03, 0.03), 6.0]) - R @ GEO.corners_m.mean(axis=0)
        q = project_points(CAM, GEO.corners_m @ R.T + t) + rng.normal(0, NOISE_PX, (len(GEO.corner_ids), 2))
        views.append(View(f"f{i}", GEO.corner_ids, GEO.corners_m, q))
    return views


def test_a_session_of_boards_seen_nearly_face_on_is_warned_about():
    """Boards tilted 4 to 16 deg from face on: the solution's poses give the largest tilt, 16 deg to a
    fraction of a degree, and the session is warned about (focal length trades against distance below
    20 deg); tilted up to 20.6 deg it is not."""
    tilts = [4.0, 7.0, 10.0, 12.0, 14.0, 16.0, 9.0, 6.0]
    views = _tilted_views(tilts)
    res = calibrate(views, CAM.image_size_px, model="k1k2")
    assert sorted(res.views_used) == sorted(v.name for v in views)
    assert res.coverage["tilt_deg_max"] == pytest.approx(16.0, abs=0.5)
    assert res.coverage["tilt_deg_median"] == pytest.approx(float(np.median(tilts)), abs=0.5)
    assert "boards tilt at most 16 deg: focal length trades against distance; add views tilted 30-40 deg" in res.warnings
    just = calibrate(_tilted_views([8.0, 12.0, 16.0, 20.6, 14.0, 18.0, 10.0, 6.0]), CAM.image_size_px, model="k1k2")
    assert 20.1 < just.coverage["tilt_deg_max"] < 21.0
    assert not any(w.startswith("boards tilt") for w in just.warnings), just.warnings


def test_split_half_removes_the_rotation_that_best_aligns_the_two_cameras_rays():
    """A wide lens (f 500 px) whose principal point moved 3 px: the rotation removed is the one that
    best aligns A's unit rays with B's (Kabsch, here by scipy), and what is left is B's projection of
    A's rays so rotated, over a pixel every 40 px from the top-left corner."""
    from scipy.spatial.transform import Rotation

    f = 500.0
    K_a = np.array([[f, 0.0, 640.0], [0.0, f, 360.0], [0.0, 0.0, 1.0]])
    K_b = K_a.copy()
    K_b[0, 2] += 3.0
    views = [View(f"v{i}", np.arange(1), np.zeros((1, 3)), np.zeros((1, 2))) for i in range(6)]
    sh = split_half(views, (1280, 720), "k1k2", f, fits={("k1k2", 0): (K_a, np.zeros(5)), ("k1k2", 1): (K_b, np.zeros(5))})
    u, v = np.meshgrid(np.arange(0.0, 1280.0, 40.0), np.arange(0.0, 720.0, 40.0))
    q = np.stack([u.ravel(), v.ravel(), np.ones(u.size)], -1)
    ray_a, ray_b = (q @ np.linalg.inv(K).T for K in (K_a, K_b))
    ray_a, ray_b = (r / np.linalg.norm(r, axis=1, keepdims=True) for r in (ray_a, ray_b))
    rot, _ = Rotation.align_vectors(ray_b, ray_a)
    p = rot.apply(ray_a) @ K_b.T
    left = np.linalg.norm(p[:, :2] / p[:, 2:] - q[:, :2], axis=1)
    assert sh["rotation_deg"] == pytest.approx(np.degrees(rot.magnitude()), rel=1e-6)
    assert sh["after_rotation_px"]["rms"] == pytest.approx(np.sqrt(np.mean(left**2)), rel=1e-6)
    assert sh["after_rotation_px"]["max"] == pytest.approx(left.max(), rel=1e-6)
    assert sh["raw_px"]["rms"] == pytest.approx(3.0, rel=1e-9)


def test_split_half_of_two_identical_halves_is_nil_not_nan():
    """The same camera twice: nothing to remove. The rotation's cosine, (trace R - 1) / 2, may round to
    a hair above 1 (it does for this camera with numpy's LAPACK here): it must read as about 0 deg, not
    as the arccos of a number above 1 (NaN)."""
    K = np.array([[8800.0 / 13, 0.0, 651.3], [0.0, 8800.0 / 13, 355.2], [0.0, 0.0, 1.0]])
    views = [View(f"v{i}", np.arange(1), np.zeros((1, 3)), np.zeros((1, 2))) for i in range(6)]
    sh = split_half(views, (1280, 720), "k1k2", None, fits={("k1k2", 0): (K, np.zeros(5)), ("k1k2", 1): (K.copy(), np.zeros(5))})
    assert np.isfinite(sh["rotation_deg"]) and sh["rotation_deg"] < 1e-5
    assert sh["raw_px"]["max"] < 1e-9 and sh["after_rotation_px"]["max"] < 1e-9  # a pixel there and back: rounding


def test_split_half_solves_the_even_and_the_odd_views_when_given_no_fits():
    """Without the model choice's fits, the halves are the even and the odd views, each solved alone
    (recomputed here with OpenCV from the default seed, for a k1k2 model)."""
    from calib.intrinsics import MODELS

    views = views_for(CAM, 8, np.random.default_rng(6))
    sh = split_half(views, CAM.image_size_px, "k1k2", None)
    flags, n = MODELS["k1k2"]
    for h in (0, 1):
        half = views[h::2]
        _, K, _, _, _ = cv2.calibrateCamera([v.p_board.astype(np.float32) for v in half],
                                            [v.q_px.astype(np.float32) for v in half], CAM.image_size_px,
                                            None, None, flags=flags)
        assert sh["fx_px"][h] == pytest.approx(K[0, 0], rel=1e-6) and sh["cy_px"][h] == pytest.approx(K[1, 2], rel=1e-6)


def test_split_half_takes_each_halfs_distortion():
    """The same K, B's lens with k1 = -0.2: A's pixel lands where OpenCV projects A's ray through B's lens."""
    f = 2950.0
    K = np.array([[f, 0.0, 640.0], [0.0, f, 360.0], [0.0, 0.0, 1.0]])
    dist_b = np.array([-0.2, 0.0, 0.0, 0.0, 0.0])
    views = [View(f"v{i}", np.arange(1), np.zeros((1, 3)), np.zeros((1, 2))) for i in range(6)]
    sh = split_half(views, (1280, 720), "k1k2", f, fits={("k1k2", 0): (K, np.zeros(5)), ("k1k2", 1): (K, dist_b)})
    u, v = np.meshgrid(np.arange(0.0, 1280.0, 40.0), np.arange(0.0, 720.0, 40.0))
    q = np.stack([u.ravel(), v.ravel()], -1)
    rays = np.stack([(q[:, 0] - 640.0) / f, (q[:, 1] - 360.0) / f, np.ones(len(q))], -1)
    through_b = cv2.projectPoints(rays, np.zeros(3), np.zeros(3), K, dist_b)[0].reshape(-1, 2)
    moved = np.linalg.norm(through_b - q, axis=1)
    assert sh["raw_px"]["rms"] == pytest.approx(np.sqrt(np.mean(moved**2)), rel=1e-6)
    assert sh["raw_px"]["max"] == pytest.approx(moved.max(), rel=1e-6) and moved.max() > 1.0


def test_the_corner_threshold_is_five_robust_sigmas_of_the_residuals():
    """Corners 0.2 px noisy per axis: the radial residuals' median is 1.1774 sigma (a 2-D normal's),
    so the corner threshold is 5 x 0.2 px, less what the fit takes up (a few %), not the 0.3 px floor
    nor 1.48 times it (the 1-D MAD's factor applied again)."""
    from calib.intrinsics import _thresholds, solve

    sol = solve(views_for(CAM, 12, np.random.default_rng(1), noise_px=0.2), CAM.image_size_px, "k1k2p1p2k3",
                with_std=False)
    corner_thr, view_thr, med = _thresholds(sol)
    assert 0.93 < corner_thr < 1.0
    assert med == pytest.approx(0.2 * np.sqrt(2), rel=0.08) and view_thr == pytest.approx(2.5 * med)



def test_the_view_threshold_of_a_near_noiseless_session_is_its_median_plus_0_03_px():
    """Corners 0.005 px noisy: 2.5 x the median view RMS would be 0.02 px, tighter than the views'
    own scatter can be judged by, so the view threshold is the median plus 0.03 px."""
    from calib.intrinsics import _thresholds, solve

    sol = solve(views_for(CAM, 12, np.random.default_rng(1), noise_px=0.005), CAM.image_size_px, "k1k2p1p2k3",
                with_std=False)
    _, view_thr, med = _thresholds(sol)
    assert med < 0.01 and view_thr == pytest.approx(med + 0.03)
