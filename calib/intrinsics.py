"""Intrinsic calibration that says how far it can be trusted.

On top of ``cv2.calibrateCamera``:
- focal length seeded from the lens (``lens_mm / pixel_um * 1000``) when known;
- views far more blurred than the session's others rejected first (out of focus, or
  moving): their corners are the least certain, and a tilted board's blur varies across it;
- iterative rejection of outlier corners and views, each with its reason;
- per-parameter standard deviations (``calibrateCameraExtended``);
- the distortion model chosen from the data: candidates compared on held-out
  views (k-fold: intrinsics fitted on the other views, the held-out view's
  pose fitted alone), the simplest one that predicts them as well as the best;
- split-half cross-validation: the two halves' cameras compared across the
  image after removing the rotation they may trade for a principal point
  (what a telephoto lens hides from the RMS), and a verdict;
- coverage of the image and of board tilts.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np

from calib.camera import CameraModel, project_points, unproject_points_z1
from calib.covariance import FREE_PARAMETERS, INTRINSIC_NAMES, ParameterCovariance

__all__ = ["View", "MODELS", "Solution", "CalibrationResult", "solve", "calibrate", "choose_model", "split_half",
           "coverage", "verdict", "intrinsics_covariance", "blurred_views"]

#: candidate distortion models, simplest first: (OpenCV flags, number of coefficients written)
MODELS = {
    "k1k2": (cv2.CALIB_FIX_K3 | cv2.CALIB_ZERO_TANGENT_DIST, 5),
    "k1k2p1p2": (cv2.CALIB_FIX_K3, 5),
    "k1k2k3": (cv2.CALIB_ZERO_TANGENT_DIST, 5),
    "k1k2p1p2k3": (0, 5),
    "rational": (cv2.CALIB_RATIONAL_MODEL, 8),
}
_STD_NAMES = INTRINSIC_NAMES


@dataclass
class View:
    """One image's observations: corner ids, their board points (N, 3) and pixels (N, 2)."""

    name: str
    ids: np.ndarray
    p_board: np.ndarray
    q_px: np.ndarray
    blur_px: float | None = None  # the corners' blur index (calib.detect.Detection.blur_px), when measured


@dataclass
class Solution:
    camera: CameraModel
    model: str
    rms_px: float
    std: dict  # parameter -> standard deviation
    view_rms_px: list
    rvecs: list
    tvecs: list
    residuals: list  # per view (N, 2) observed - projected
    covariance: ParameterCovariance | None = None  # of the model's free intrinsics (with_std only)
    observed_px: list = field(default_factory=list)  # per view (N, 2): the corners the residuals belong to


@dataclass
class CalibrationResult:
    solution: Solution
    views_used: list
    views_rejected: list  # [{"view", "reason"}]
    corners_rejected: int
    model_scores: dict  # model -> held-out RMS px
    split_half: dict
    coverage: dict
    warnings: list = field(default_factory=list)


def _K0(image_size, f_px: float | None, views: list[View] | None = None) -> np.ndarray:
    """Initial camera matrix: the lens's focal length if known, else OpenCV's homography estimate."""
    w, h = image_size
    f = f_px
    if not f and views:
        K = cv2.initCameraMatrix2D([v.p_board.astype(np.float32) for v in views],
                                   [v.q_px.astype(np.float32) for v in views], tuple(image_size))
        f = float(np.sqrt(K[0, 0] * K[1, 1])) if np.isfinite(K).all() and K[0, 0] > 0 else None
    f = f or 1.2 * max(w, h)
    return np.array([[f, 0, (w - 1) / 2], [0, f, (h - 1) / 2], [0, 0, 1.0]])


def solve(views: list[View], image_size, model: str, f_init_px: float | None = None, *,
          with_std: bool = True) -> Solution:
    """One OpenCV solve of ``views`` with ``model``; ``f_init_px`` seeds the focal length.

    ``with_std=False`` skips the parameter uncertainties (the rejection rounds do not need them).
    """
    flags, n = MODELS[model]
    K = _K0(image_size, f_init_px, views)
    flags |= cv2.CALIB_USE_INTRINSIC_GUESS
    obj = [v.p_board.astype(np.float32) for v in views]
    img = [v.q_px.astype(np.float32) for v in views]
    crit = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 100, 1e-10)
    if with_std:
        rms, K, dist, rvecs, tvecs, std_i, _, _ = cv2.calibrateCameraExtended(
            obj, img, tuple(image_size), K, np.zeros(n), flags=flags, criteria=crit)
        std_i = std_i.ravel()
    else:
        rms, K, dist, rvecs, tvecs = cv2.calibrateCamera(obj, img, tuple(image_size), K, np.zeros(n), flags=flags,
                                                         criteria=crit)
        std_i = np.zeros(0)
    dist = dist.ravel()[:n]
    cam = CameraModel(tuple(image_size), float(K[0, 0]), float(K[1, 1]), float(K[0, 2]), float(K[1, 2]), tuple(dist))
    std = {name: float(std_i[i]) for i, name in enumerate(_STD_NAMES[: 4 + n]) if i < len(std_i)}
    residuals = []
    for v, r, t in zip(views, rvecs, tvecs):
        R, _ = cv2.Rodrigues(r)
        residuals.append(v.q_px - project_points(cam, v.p_board @ R.T + t.ravel()))
    view_rms = [float(np.sqrt((e**2).sum(axis=1).mean())) for e in residuals]
    cov = intrinsics_covariance(views, rvecs, tvecs, cam, model) if with_std else None
    return Solution(cam, model, float(rms), std, view_rms, list(rvecs), list(tvecs), residuals, cov,
                    [v.q_px for v in views])


def intrinsics_covariance(views, rvecs, tvecs, camera, model: str) -> ParameterCovariance:
    """Covariance of the free intrinsics of ``model`` from a solution's views and poses.

    What mrcal reports, and what OpenCV's ``calibrateCameraExtended`` reduces to standard
    deviations: the least-squares covariance ``s^2 (J^T J)^-1`` over the free intrinsics
    and every view's pose, the poses eliminated by their Schur complement, ``s^2`` the
    residuals' variance.

    ``views``: ``calib.intrinsics.View`` (board points, pixels); ``rvecs``, ``tvecs`` their
    solved poses; ``camera`` the solved ``CameraModel``.
    """
    names = FREE_PARAMETERS[model]
    cols = [6 + INTRINSIC_NAMES.index(n) for n in names]
    n_dist = 8 if model == "rational" else 5
    dist = np.zeros(n_dist)
    dist[:len(camera.dist)] = camera.dist[:n_dist]
    p = len(names)
    A = np.zeros((p, p))
    sq, n_res = 0.0, 0
    for v, r, t in zip(views, rvecs, tvecs):
        q, J = cv2.projectPoints(np.asarray(v.p_board, np.float64), np.asarray(r, np.float64),
                                 np.asarray(t, np.float64), camera.K, dist)
        e = v.q_px - q.reshape(-1, 2)
        sq += float((e**2).sum())
        n_res += e.size
        Ji, Jp = J[:, cols], J[:, :6]
        C = Jp.T @ Jp
        B = Ji.T @ Jp
        A += Ji.T @ Ji - B @ np.linalg.pinv(C) @ B.T
    dof = max(n_res - p - 6 * len(views), 1)
    return ParameterCovariance(names, np.linalg.pinv(A) * (sq / dof))  # pinv: a degenerate session does not raise


def _fit_K_dist(views: list[View], image_size, model: str, f_init) -> tuple[np.ndarray, np.ndarray]:
    """Just K and the distortion (no uncertainties): the cheap solve cross-validation repeats."""
    flags, n = MODELS[model]
    crit = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 100, 1e-10)
    _, K, dist, _, _ = cv2.calibrateCamera([v.p_board.astype(np.float32) for v in views],
                                           [v.q_px.astype(np.float32) for v in views], tuple(image_size),
                                           _K0(image_size, f_init, views), np.zeros(n),
                                           flags=flags | cv2.CALIB_USE_INTRINSIC_GUESS, criteria=crit)
    return K, dist.ravel()[:n]


def _heldout_rms(test: list[View], image_size, fit: tuple[np.ndarray, np.ndarray]) -> float:
    """RMS reprojection error of views ``test`` (each view's pose fitted alone) under intrinsics ``fit = (K, dist)``."""
    K, dist = fit
    cam = CameraModel(tuple(image_size), float(K[0, 0]), float(K[1, 1]), float(K[0, 2]), float(K[1, 2]), tuple(dist))
    sq, n = 0.0, 0
    for v in test:
        ok, r, t = cv2.solvePnP(v.p_board, v.q_px, cam.K, cam.dist_array)
        if not ok:
            continue
        R, _ = cv2.Rodrigues(r)
        e = v.q_px - project_points(cam, v.p_board @ R.T + t.ravel())
        sq += float((e**2).sum())
        n += len(e)
    return float(np.sqrt(sq / max(n, 1)))


_FIXED = {"k1k2": ("p1", "p2", "k3"), "k1k2p1p2": ("k3",), "k1k2k3": ("p1", "p2"), "k1k2p1p2k3": (), "rational": ()}


def choose_model(views: list[View], image_size, f_init, tolerance: float = 0.02, n_sigma: float = 3.0,
                 fits: dict | None = None):
    """The simplest model that predicts held-out views as well as the best, fixing no term the data show.

    Held-out RMS is two-fold: intrinsics fitted on the even views predict the
    odd ones (each view's pose fitted alone) and the other way round; the two
    fits are the split-half cameras too (``fits`` collects them by model).
    Held-out RMS alone cannot see every term: with a narrow field of view a
    little decentering (p1, p2) is absorbed by a principal point moved by
    pixels, at no cost in RMS. So a model that fixes terms is only taken when
    the full model finds those terms indistinguishable from zero (within
    ``n_sigma`` of their standard deviation).
    """
    fits = {} if fits is None else fits
    halves = (views[0::2], views[1::2])

    def score(model: str) -> float:
        for h, part in enumerate(halves):
            if (model, h) not in fits:
                fits[(model, h)] = _fit_K_dist(part, image_size, model, f_init)
        sq = [_heldout_rms(halves[h], image_size, fits[(model, 1 - h)]) ** 2 for h in (0, 1)]
        return float(np.sqrt(np.mean(sq)))

    full = solve(views, image_size, "k1k2p1p2k3", f_init)
    value = dict(zip(_STD_NAMES[4:], full.camera.dist))  # k1, k2, p1, p2, k3, each with its sigma in full.std
    shown = {t for t in ("p1", "p2", "k3") if abs(value[t]) > n_sigma * max(full.std[t], 1e-12)}
    # the two richest models set the bar; simpler ones are scored, simplest first, until one meets it
    scores = {m: score(m) for m in ("k1k2p1p2k3", "rational")}
    best = min(scores.values())
    for m in MODELS:
        if shown & set(_FIXED[m]):
            continue
        if m not in scores:
            scores[m] = score(m)
        if scores[m] <= best * (1 + tolerance):
            return m, scores
    return "k1k2p1p2k3", scores


def _thresholds(sol: Solution) -> tuple[float, float, float]:
    """(corner threshold px, view threshold px, median view RMS px) of a solution."""
    all_r = np.concatenate([np.linalg.norm(r, axis=1) for r in sol.residuals])
    sigma = np.median(all_r) / 1.1774 + 1e-9  # robust per-axis sigma: the median of a 2-D normal error is 1.1774 sigma
    med_view = float(np.median(sol.view_rms_px))
    return max(5.0 * sigma, 0.3), max(2.5 * med_view, med_view + 0.03), med_view


def _view_reason(rms: float, med: float, frac: float, corner_thr: float) -> str:
    return (f"view RMS {rms:.3f} px ({rms / med:.1f} x the median {med:.3f} px), {frac:.0%} of its corners off by "
            f"more than {corner_thr:.2f} px: a bowed board, motion or rolling shutter?")


def _heldout_view_fit(sol: Solution, v: View, corner_thr: float) -> tuple[float, float]:
    """RMS and share of corners beyond the threshold of a view fitted alone with the final intrinsics."""
    ok, r, t = cv2.solvePnP(v.p_board, v.q_px, sol.camera.K, sol.camera.dist_array)
    if not ok:
        return float("inf"), 1.0
    R, _ = cv2.Rodrigues(r)
    e = np.linalg.norm(v.q_px - project_points(sol.camera, v.p_board @ R.T + t.ravel()), axis=1)
    return float(np.sqrt((e**2).mean())), float((e > corner_thr).mean())


def coverage(views: list[View], image_size, rvecs=None, cells=(8, 6)) -> dict:
    """Share of image cells with corners, and the spread of board tilts."""
    w, h = image_size
    grid = np.zeros((cells[1], cells[0]), int)
    for v in views:
        cx = np.clip((v.q_px[:, 0] / w * cells[0]).astype(int), 0, cells[0] - 1)
        cy = np.clip((v.q_px[:, 1] / h * cells[1]).astype(int), 0, cells[1] - 1)
        np.add.at(grid, (cy, cx), 1)
    tilts = []
    for r in rvecs or []:
        R, _ = cv2.Rodrigues(r)
        tilts.append(float(np.degrees(np.arccos(abs(R[2, 2])))))
    return {"cells": list(cells), "corners_per_cell": grid.tolist(), "covered_fraction": float((grid > 0).mean()),
            "tilt_deg_max": max(tilts) if tilts else None, "tilt_deg_median": float(np.median(tilts)) if tilts else None}


def _rays_grid(cam: CameraModel, step: int = 40) -> tuple[np.ndarray, np.ndarray]:
    w, h = cam.image_size_px
    u, v = np.meshgrid(np.arange(0, w, step, dtype=float), np.arange(0, h, step, dtype=float))
    q = np.stack([u.ravel(), v.ravel()], -1)
    p = unproject_points_z1(cam, q)
    return q, p / np.linalg.norm(p, axis=1, keepdims=True)


def split_half(views: list[View], image_size, model: str, f_init, fits: dict | None = None) -> dict:
    """Solve on two halves of the views; compare the two cameras across the image.

    ``raw_px``: where a pixel of camera A lands through camera B; ``after_rotation_px``:
    the same once the best rotation between the two is removed (a principal point
    that moved by trading against the rotation shows in the first, not the second).
    """
    if len(views) < 6:
        return {"available": False, "reason": f"needs at least 6 views, got {len(views)}"}
    def camera_of(h):
        fit = (fits or {}).get((model, h))
        K, dist = fit if fit is not None else _fit_K_dist(views[h::2], image_size, model, f_init)
        return CameraModel(tuple(image_size), float(K[0, 0]), float(K[1, 1]), float(K[0, 2]), float(K[1, 2]), tuple(dist))

    a, b = camera_of(0), camera_of(1)
    q, ra = _rays_grid(a)
    _, rb = _rays_grid(b)
    raw = np.linalg.norm(project_points(b, ra) - q, axis=1)
    U, _, Vt = np.linalg.svd(rb.T @ ra)  # Kabsch: R ra ~ rb
    D = np.diag([1, 1, np.sign(np.linalg.det(U @ Vt))])
    R = U @ D @ Vt
    rot = np.linalg.norm(project_points(b, ra @ R.T) - q, axis=1)
    angle = float(np.degrees(np.arccos(np.clip((np.trace(R) - 1) / 2, -1, 1))))
    return {"available": True, "fx_px": [a.fx, b.fx], "fy_px": [a.fy, b.fy], "cx_px": [a.cx, b.cx], "cy_px": [a.cy, b.cy],
            "raw_px": {"rms": float(np.sqrt((raw**2).mean())), "max": float(raw.max())},
            "after_rotation_px": {"rms": float(np.sqrt((rot**2).mean())), "max": float(rot.max())},
            "rotation_deg": angle}


def _reject_outliers(views: list[View], image_size, model: str, f_init_px, min_views: int):
    """(solution, views kept, views held out, corners dropped) after outlier rejection.

    Corners that do not fit go first (a corner refined onto the wrong feature); then views,
    one at a time, the worst first, so that a few bad views cannot inflate the median and
    take good ones with them. Every round either drops corners, holds out a view or stops:
    it ends. The solution returned is of the views kept.
    """
    current, held_out, dropped = list(views), [], 0
    while True:
        sol = solve(current, image_size, model, f_init_px, with_std=False)
        corner_thr, view_thr, _ = _thresholds(sol)
        changed = False
        off = [float((np.linalg.norm(r, axis=1) > corner_thr).mean()) for r in sol.residuals]
        for i, (v, r) in enumerate(zip(current, sol.residuals)):
            good = np.linalg.norm(r, axis=1) <= corner_thr
            if good.all() or off[i] > 0.1:  # a view largely off is a bad view, not a few bad corners
                continue
            dropped += int((~good).sum())
            current[i] = View(v.name, v.ids[good], v.p_board[good], v.q_px[good], v.blur_px)
            changed = True
        if changed:
            continue
        if len(current) <= min_views:
            return sol, current, held_out, dropped
        score = [max(vr / view_thr, f / 0.1) for vr, f in zip(sol.view_rms_px, off)]
        worst = int(np.argmax(score))
        if score[worst] <= 1.0:
            return sol, current, held_out, dropped
        held_out.append(current.pop(worst))


def _second_chance(sol: Solution, held_out: list[View]) -> tuple[list[View], list[dict]]:
    """(views readmitted, views rejected with their reasons): each held-out view fitted alone
    against the final intrinsics ``sol``, readmitted when its RMS is within the view threshold
    and at most 10 % of its corners beyond the corner threshold."""
    corner_thr, view_thr, med = _thresholds(sol)
    readmitted, rejected = [], []
    for v in held_out:
        rms, frac = _heldout_view_fit(sol, v, corner_thr)
        if rms <= view_thr and frac <= 0.1:
            readmitted.append(v)
        else:
            rejected.append({"view": v.name, "reason": _view_reason(rms, med, frac, corner_thr)})
    return readmitted, rejected


#: a view is blurred beyond the session when its blur index exceeds both this many times the
#: session's median and the median plus ``BLUR_MARGIN_PX``
BLUR_FACTOR = 2.0
BLUR_MARGIN_PX = 1.0


def blurred_views(views: list[View]) -> list[dict]:
    """The views far more blurred than the session's median (``BLUR_FACTOR``, ``BLUR_MARGIN_PX``), with reasons."""
    blur = np.array([np.nan if v.blur_px is None else v.blur_px for v in views], np.float64)
    if np.isfinite(blur).sum() < 3:
        return []
    med = float(np.nanmedian(blur))
    limit = max(BLUR_FACTOR * med, med + BLUR_MARGIN_PX)
    return [{"view": v.name, "reason": f"blurred {b:.1f} px against the session's median {med:.1f} px (over {limit:.1f}): "
                                       "out of focus or moving; recapture it sharp"}
            for v, b in zip(views, blur) if np.isfinite(b) and b > limit]


def calibrate(views: list[View], image_size, *, model: str | None = None, f_init_px: float | None = None,
              min_views: int = 4) -> CalibrationResult:
    """The whole procedure: reject, choose the model, solve, cross-validate, judge."""
    blurred = blurred_views(views)
    if len(views) - len(blurred) >= min_views:
        gone = {b["view"] for b in blurred}
        views = [v for v in views if v.name not in gone]
    else:
        blurred = []
    if len(views) < min_views:
        raise ValueError(f"views: need at least {min_views} usable views, got {len(views)}")
    sol, current, held_out, dropped = _reject_outliers(views, image_size, model or "k1k2p1p2k3", f_init_px, min_views)
    readmitted, rejected = _second_chance(sol, held_out)
    rejected = blurred + rejected
    current += readmitted  # at least min_views: rejection holds out no view once min_views are left
    scores, fits = {}, {}
    if model is None:
        model, scores = choose_model(current, image_size, f_init_px, fits=fits)
    sol = solve(current, image_size, model, f_init_px)
    half = split_half(current, image_size, model, f_init_px, fits)
    cov = coverage(current, image_size, sol.rvecs)
    warnings = []
    if cov["covered_fraction"] < 0.6:
        warnings.append(f"corners cover only {cov['covered_fraction']:.0%} of the image: add views near the "
                        f"borders and corners")
    if cov["tilt_deg_max"] < 20:  # every view has its pose: never None here
        warnings.append(f"boards tilt at most {cov['tilt_deg_max']:.0f} deg: focal length trades against distance; "
                        "add views tilted 30-40 deg")
    return CalibrationResult(sol, [v.name for v in current], rejected, dropped, scores, half, cov, warnings)


def verdict(result: CalibrationResult, n_sigma: float = 3.0) -> tuple[bool, list[str]]:
    """Trustworthy or not, and what to do about it.

    The two halves of a session each have about sqrt(2) times the full
    solution's standard deviation, so their difference about 2 times: a
    difference beyond ``n_sigma`` of that says the reported uncertainty is not
    to be believed (too few views, too little tilt, a bad view left in).
    """
    problems, notes = [], list(result.warnings)
    sh = result.split_half
    sol = result.solution
    if not sh.get("available"):
        problems.append(f"no split-half check ({sh.get('reason')}): add views")
    else:
        for name in ("fx", "fy", "cx", "cy"):
            a, b = sh[f"{name}_px"]
            limit = n_sigma * 2.0 * sol.std.get(name, 0.0)
            if abs(a - b) > max(limit, 1e-9):
                problems.append(f"{name} differs by {abs(a - b):.2f} px between the two halves of the session, more than "
                                f"{n_sigma:g} x its expected spread ({limit:.2f} px): add views (more tilt, the whole image)")
        raw, rot = sh["raw_px"]["rms"], sh["after_rotation_px"]["rms"]
        if raw > 2 * rot + 0.2:
            notes.append(f"the halves differ by {raw:.2f} px RMS as they are but {rot:.2f} px once a {sh['rotation_deg']:.3f} deg "
                         "rotation is removed: the principal point trades against the camera's rotation (narrow field "
                         "of view); measure the pitch with these same intrinsics")
    if sol.rms_px > 0.5:
        problems.append(f"reprojection RMS {sol.rms_px:.2f} px is high: check the target file, focus and exposure")
    return not problems, problems + notes

