"""Straight-line fits that minimize orthogonal distances (total least squares).

Pure geometry (numpy only). Ordinary y-on-x regression is wrong for steep
lines (window side edges are near-vertical); TLS treats both axes alike.
A fit that cannot be made returns a falsy ``FitFailure`` with its reason.

>>> fit = fit_line_tls([[0.0, 0.0], [0.0, 1.0], [0.0, 2.0]])
>>> bool(fit), [round(abs(float(c)), 6) for c in fit.direction]
(True, [0.0, 1.0])
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from calib.shapes import as_points

__all__ = ["LineFit", "FitFailure", "fit_line_tls", "fit_line_robust"]


@dataclass(frozen=True)
class LineFit:
    """A fitted 2-D line ``point + t * direction``.

    Attributes
    ----------
    point : (2,) float
        Weighted centroid of the inliers.
    direction : (2,) float
        Unit direction, sign chosen so the larger component is positive.
    rms : float
        RMS orthogonal distance of the inliers.
    inliers : (N,) bool
    """

    point: np.ndarray
    direction: np.ndarray
    rms: float
    inliers: np.ndarray

    def __bool__(self) -> bool:
        return True

    @property
    def normal(self) -> np.ndarray:
        """(2,) unit normal (direction rotated by +90 degrees)."""
        return np.array([-self.direction[1], self.direction[0]])

    def distances(self, points) -> np.ndarray:
        """Signed orthogonal distances of ``points (..., 2)`` from the line."""
        p = as_points(points, 2, "points")
        return (p - self.point) @ self.normal


@dataclass(frozen=True)
class FitFailure:
    """No line could be fitted; ``reason`` says why. Falsy."""

    reason: str

    def __bool__(self) -> bool:
        return False


def fit_line_tls(points, weights=None) -> LineFit | FitFailure:
    """Total-least-squares line through ``points (N, 2)``, optionally weighted ``(N,)``."""
    p = as_points(points, 2, "points").reshape(-1, 2)
    w = np.ones(len(p)) if weights is None else np.asarray(weights, dtype=np.float64).ravel()
    if w.shape != (len(p),):
        raise ValueError(f"weights: expected {len(p)} values, got {w.shape}")
    ok = np.isfinite(p).all(axis=1) & np.isfinite(w) & (w > 0)
    if ok.sum() < 2:
        return FitFailure(f"need at least 2 finite points, got {int(ok.sum())}")
    return _tls(p[ok], w[ok], ok)


def _tls(pw: np.ndarray, ww: np.ndarray, inliers: np.ndarray) -> LineFit | FitFailure:
    """TLS line through finite points ``pw (M, 2)`` with positive weights ``ww (M,)``; ``inliers`` as given.

    The 2x2 scatter matrix's principal axis in closed form (no eigensolver:
    the robust loop calls this often, for few points).
    """
    ws = ww.sum()
    c = ww @ pw / ws
    d = pw - c
    wd = d * ww[:, None]
    sxx, sxy, syy = float(wd[:, 0] @ d[:, 0]) / ws, float(wd[:, 0] @ d[:, 1]) / ws, float(wd[:, 1] @ d[:, 1]) / ws
    if 0.5 * (sxx + syy) + np.hypot(0.5 * (sxx - syy), sxy) <= 1e-18:  # all points (nearly) at the centroid
        return FitFailure("points coincide: no direction")
    theta = 0.5 * np.arctan2(2.0 * sxy, sxx - syy)
    direction = np.array([np.cos(theta), np.sin(theta)])
    if direction[np.argmax(np.abs(direction))] < 0:
        direction = -direction
    off = d @ np.array([-direction[1], direction[0]])
    rms = float(np.sqrt(max(float(ww @ (off * off)) / ws, 0.0)))
    return LineFit(point=c, direction=direction, rms=rms, inliers=inliers)


def _median(a: np.ndarray) -> float:
    """``np.median`` of a 1-D array (the same value), without its overhead: the robust loop calls it often."""
    n = len(a)
    k = n // 2
    if n % 2:
        return float(np.partition(a, k)[k])
    part = np.partition(a, (k - 1, k))
    return float(np.mean(part[k - 1:k + 1]))


#: Below this many points the robust fit starts from all of them, not from a least-median start.
LMEDS_MIN_POINTS = 5
LMEDS_CANDIDATES = 96
LMEDS_SCORE_POINTS = 256


def _lmeds_inliers(p: np.ndarray, keep: np.ndarray, threshold_px: float | None) -> np.ndarray:
    """Start set of the robust fit: the points near the least-median-of-squares line.

    A least-squares start lets one far point at the end of a short run of
    points tilt the line enough to hide itself (its residual inflates the
    scale estimate). Candidate lines through pairs of points (the same pairs
    every call: deterministic) are scored by their median absolute residual;
    the best one's points within 3 robust sigmas start the refinement.
    """
    idx = np.flatnonzero(keep)
    n = len(idx)
    q = p[idx]
    c = q.mean(axis=0)
    axis = np.linalg.eigh(np.cov((q - c).T))[1][:, 1]
    order = idx[np.argsort((q - c) @ axis)]
    # pairs spread along the points (long baselines), then a fixed pseudo-random set
    i = np.arange(n // 2)
    pairs = [np.stack([order[i], order[i + n // 2]], -1)]
    rng = np.random.default_rng(0)
    pairs.append(rng.integers(0, n, size=(LMEDS_CANDIDATES, 2)))
    pairs[1] = idx[pairs[1]]
    pr = np.concatenate(pairs)
    pr = pr[np.linspace(0, len(pr) - 1, min(len(pr), LMEDS_CANDIDATES)).astype(int)]
    a, b = p[pr[:, 0]], p[pr[:, 1]]
    d = b - a
    ln = np.linalg.norm(d, axis=1)
    ok = ln > 1e-9
    if not ok.any():
        return keep
    a, nrm = a[ok], np.stack([-d[ok, 1], d[ok, 0]], -1) / ln[ok, None]
    # candidates are scored on at most LMEDS_SCORE_POINTS points spread along the run
    score_q = q[np.unique(np.linspace(0, n - 1, min(n, LMEDS_SCORE_POINTS)).astype(int))]
    med = np.median(np.abs(score_q @ nrm.T - np.einsum("kj,kj->k", nrm, a)[None, :]), axis=0)
    best = int(np.argmin(med))
    thr = threshold_px if threshold_px is not None else max(3.0 * 1.4826 * med[best], 0.05)
    start = np.zeros_like(keep)
    start[idx[np.abs((q - a[best]) @ nrm[best]) <= thr]] = True
    return start if start.sum() >= 2 else keep


def fit_line_robust(points, *, threshold_px: float | None = None, max_iterations: int = 10,
                    min_inliers: int = 2, weights=None, start=None) -> LineFit | FitFailure:
    """TLS line with iterative outlier rejection.

    Starts from the points near a least-median-of-squares line (from
    ``LMEDS_MIN_POINTS`` points on), or from the inlier mask ``start`` (N,)
    when given (a refit of points moved a little). Points farther than ``threshold_px`` from
    the current fit (default: 3 robust sigmas, from the median absolute
    deviation, at least 0.05 px) are dropped and the line refitted until the
    inlier set stops changing.
    """
    if max_iterations < 1:
        raise ValueError(f"max_iterations: must be at least 1, got {max_iterations}")
    p = as_points(points, 2, "points").reshape(-1, 2)
    w = np.ones(len(p)) if weights is None else np.asarray(weights, dtype=np.float64).ravel()
    keep = np.isfinite(p).all(axis=1)
    if start is not None and np.asarray(start, bool).shape == keep.shape and (keep & start).sum() >= 2:
        keep = keep & np.asarray(start, bool)
    elif keep.sum() >= LMEDS_MIN_POINTS:
        keep = _lmeds_inliers(p, keep, threshold_px)
    finite = np.isfinite(p).all(axis=1)
    pz = np.where(finite[:, None], p, 0.0)
    usable = finite & np.isfinite(w) & (w > 0)
    for _ in range(max_iterations):
        if keep.sum() < min_inliers:
            return FitFailure(f"only {int(keep.sum())} inliers left, need {min_inliers}")
        k = keep & usable
        if k.sum() < 2:
            return FitFailure(f"need at least 2 finite points, got {int(k.sum())}")
        fit = _tls(p[k], w[k], k)
        if not fit:
            return fit
        r = np.abs(np.where(finite, (pz - fit.point) @ fit.normal, np.inf))
        if threshold_px is None:
            mad = _median(r[keep])
            thr = max(3.0 * 1.4826 * mad, 0.05)
        else:
            thr = threshold_px
        new_keep = r <= thr
        if np.array_equal(new_keep, keep):
            break
        keep = new_keep
    if keep.sum() < min_inliers:
        return FitFailure(f"only {int(keep.sum())} inliers left, need {min_inliers}")
    return LineFit(point=fit.point, direction=fit.direction, rms=fit.rms, inliers=keep)
