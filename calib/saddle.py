"""Sub-pixel X-junction corners: the saddle point of a quadratic fitted to the image.

A checkerboard corner (and a ChArUco corner, and the junction of a Kalibr AprilGrid
tag's border with the small square in the gap beside it) is an X-junction: two
straight edges crossing. The pattern is point-symmetric about the crossing, and so is
its image through any point-symmetric blur (lens, defocus, pixel area) and any
monotone tone curve (gamma): the image's gradient vanishes there and the crossing is
a saddle point of the intensity. Fitting ``I(x, y) ~ a x^2 + b xy + c y^2 + d x + e y
+ f`` to a Gaussian-weighted window about the current estimate and stepping to the
fit's stationary point, repeated until the step is tiny, finds it without the bias of
``cv2.cornerSubPix`` (whose gradient-orthogonality criterion weights the window's
pixels by gradient strength and is pulled by the edges' blur and by perspective):
on rendered telephoto captures it takes the corner error from about 0.03-0.04 px RMS
to about 0.01 px (benchmarks/bench_calib.py).

The window must stay inside the junction's clean area (no other edge in it):
``window_radius_px`` sizes it from the target's geometry and each corner's own image
scale. Pure numerics, no I/O.
"""

from __future__ import annotations

from functools import lru_cache

import cv2
import numpy as np

from calib.targets import junction_clear_m

__all__ = ["saddle_refine", "prefilter", "prefilter_sigma_px", "junction_blur_px", "window_radius_px", "WINDOW_OF_CLEAR"]

WINDOW_OF_CLEAR = 0.7  # the fit window's radius as a share of the corner's clean radius


def prefilter_sigma_px(radius_px: float) -> float:
    """The Gaussian smoothing ``prefilter`` applies for a window of ``radius_px``."""
    return float(np.clip(0.3 * radius_px, 0.8, 1.5))


def prefilter(gray: np.ndarray, radius_px: float) -> np.ndarray:
    """The image as float32, smoothed a little (noise) for a window of ``radius_px``."""
    return cv2.GaussianBlur(np.asarray(gray, dtype=np.float32), (0, 0), prefilter_sigma_px(radius_px))


def min_scale_px_per_m(p_board: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Each corner's smallest image scale (px per board metre, along the board's most foreshortened
    direction), from the homography of the board onto the image through the corners found."""
    if len(q) < 4:
        return np.full(len(q), np.nan)
    H, _ = cv2.findHomography(p_board[:, :2], q, 0)
    if H is None:
        return np.full(len(q), np.nan)
    x, y = p_board[:, 0], p_board[:, 1]
    den = H[2, 0] * x + H[2, 1] * y + H[2, 2]
    u = (H[0, 0] * x + H[0, 1] * y + H[0, 2]) / den
    v = (H[1, 0] * x + H[1, 1] * y + H[1, 2]) / den
    J = np.stack([np.stack([(H[0, 0] - u * H[2, 0]) / den, (H[0, 1] - u * H[2, 1]) / den], -1),
                  np.stack([(H[1, 0] - v * H[2, 0]) / den, (H[1, 1] - v * H[2, 1]) / den], -1)], axis=1)
    return np.linalg.svd(J, compute_uv=False)[:, -1]


def window_radius_px(target, p_board: np.ndarray, q: np.ndarray) -> np.ndarray:
    """The fit window's radius for each corner (board points ``p_board`` (N, 3) seen at ``q`` (N, 2)):
    ``WINDOW_OF_CLEAR`` of the target's clean radius at the corner's smallest scale, 2-8 px."""
    scale = min_scale_px_per_m(p_board, q)
    scale = np.where(np.isfinite(scale), scale, np.nanmedian(scale) if np.isfinite(scale).any() else 0.0)
    return np.clip(WINDOW_OF_CLEAR * junction_clear_m(target) * scale, 2.0, 8.0)


def _projector(radius: int) -> tuple[np.ndarray, np.ndarray]:
    """(offsets (M, 2), P (6, M)): coefficients = patch @ P.T for the weighted quadratic fit."""
    yy, xx = np.mgrid[-radius:radius + 1, -radius:radius + 1].astype(np.float64)
    x, y = xx.ravel(), yy.ravel()
    w = np.sqrt(np.exp(-(x**2 + y**2) / (2.0 * (radius / 2.0) ** 2)))
    A = np.stack([x**2, x * y, y**2, x, y, np.ones_like(x)], axis=1)
    P = np.linalg.pinv(A * w[:, None]) * w[None, :]
    return np.stack([x, y], axis=1), P


def _fit(img: np.ndarray, c: np.ndarray, offsets: np.ndarray, P: np.ndarray):
    """Patches about points ``c`` (k, 2), whether they lie inside the image, and the quadratic's coefficients."""
    h, w = img.shape[:2]
    pts = c[:, None, :] + offsets[None]  # (k, M, 2)
    inside = ((pts[..., 0] >= 0) & (pts[..., 0] <= w - 1) & (pts[..., 1] >= 0) & (pts[..., 1] <= h - 1)).all(1)
    # bilinear in float64: cv2.remap quantizes positions to 1/32 px, a bias of up to 0.016 px here
    x0 = np.clip(np.floor(c[:, 0]), 0, w - 2)[:, None] + offsets[None, :, 0]
    y0 = np.clip(np.floor(c[:, 1]), 0, h - 2)[:, None] + offsets[None, :, 1]
    fx = (c[:, 0] - np.clip(np.floor(c[:, 0]), 0, w - 2))[:, None]
    fy = (c[:, 1] - np.clip(np.floor(c[:, 1]), 0, h - 2))[:, None]
    xi = np.clip(x0, 0, w - 2).astype(np.intp)
    yi = np.clip(y0, 0, h - 2).astype(np.intp)
    f = np.asarray(img, np.float64)
    patch = ((1 - fy) * ((1 - fx) * f[yi, xi] + fx * f[yi, xi + 1]) + fy * ((1 - fx) * f[yi + 1, xi] + fx * f[yi + 1, xi + 1]))
    return patch, inside, (patch @ P.T).T


@lru_cache(maxsize=16)
def _blur_table(radius: int) -> tuple[np.ndarray, np.ndarray]:
    """(blur grid px, ``_curvature_per_contrast`` on it) for one window radius: built once."""
    grid = np.geomspace(0.2, 12.0, 200)
    return grid, _curvature_per_contrast(radius, grid)


def _curvature_per_contrast(radius: int, sigma_px: np.ndarray) -> np.ndarray:
    """The fit's saddle curvature ``sqrt(-det H)`` per half the window's range of values (what
    ``junction_blur_px`` measures) for an ideal X-junction ``erf(x / (sqrt(2) s)) erf(y / (sqrt(2) s))``
    blurred by each ``s`` of ``sigma_px``."""
    from scipy.special import erf

    offsets, P = _projector(radius)
    s = np.asarray(sigma_px, np.float64)[:, None] * np.sqrt(2.0)
    patch = erf(offsets[None, :, 0] / s) * erf(offsets[None, :, 1] / s)
    a, b, c, _, _, _ = (patch @ P.T).T
    return np.sqrt(np.clip(b * b - 4.0 * a * c, 0.0, None)) / (0.5 * (patch.max(axis=1) - patch.min(axis=1)))


def junction_blur_px(img: np.ndarray, q_px: np.ndarray, radius_px: float | np.ndarray, prefilter_px: float) -> np.ndarray:
    """Each X-junction's blur (px, one Gaussian sigma), from the fit's saddle curvature against its contrast.

    The same fit of an ideal blurred junction (``_curvature_per_contrast``) maps curvature
    per contrast to blur one to one; ``prefilter_px`` (the smoothing ``img`` had) is taken
    out in quadrature. Exact for square-on junctions, a fair index for oblique ones: for
    comparing a session's views, not for measuring the lens.
    """
    q = np.asarray(q_px, dtype=np.float64).reshape(-1, 2)
    radii = np.broadcast_to(np.maximum(np.rint(np.asarray(radius_px, dtype=float)), 2).astype(int), (len(q),))
    out = np.full(len(q), np.nan)
    for r in np.unique(radii):
        sel = np.flatnonzero(radii == r)
        offsets, P = _projector(int(r))
        patch, inside, (a, b, c, _, _, _) = _fit(img, q[sel], offsets, P)
        contrast = 0.5 * (patch.max(axis=1) - patch.min(axis=1))
        with np.errstate(divide="ignore", invalid="ignore"):
            k = np.sqrt(np.clip(b * b - 4.0 * a * c, 0.0, None)) / contrast
        grid, table = _blur_table(int(r))  # the curvature falls as the blur grows
        total = np.interp(k, table[::-1], grid[::-1], left=grid[-1], right=np.nan)  # flatter than the table: >= 12 px
        blur = np.sqrt(np.clip(total**2 - prefilter_px**2, 0.0, None))
        out[sel] = np.where(inside & np.isfinite(k), blur, np.nan)
    return out


def saddle_refine(img: np.ndarray, q_px: np.ndarray, radius_px: float | np.ndarray, *, iterations: int = 12,
                  tol_px: float = 1e-3) -> tuple[np.ndarray, np.ndarray]:
    """Refine corners ``q_px`` (N, 2) to the saddle point of ``img`` (float, e.g. ``prefilter``'s).

    ``radius_px``: the fit window's half size (one for all, or one per corner; rounded,
    at least 2). Returns ``(q (N, 2), ok (N,))``; a corner is not ok when the fit is no
    saddle (the window holds no X-junction), it walked further than the radius from
    where it started, it left the image, or it did not settle.
    """
    q0 = np.asarray(q_px, dtype=np.float64).reshape(-1, 2)
    n = len(q0)
    radii = np.broadcast_to(np.maximum(np.rint(np.asarray(radius_px, dtype=float)), 2).astype(int), (n,))
    q, ok = q0.copy(), np.zeros(n, bool)
    for r in np.unique(radii):
        sel = np.flatnonzero(radii == r)
        offsets, P = _projector(int(r))
        c = q0[sel].copy()
        live = np.ones(len(sel), bool)
        settled = np.zeros(len(sel), bool)
        for _ in range(iterations):
            idx = np.flatnonzero(live & ~settled)
            if idx.size == 0:
                break
            _, inside, (a, b, cc, d, e, _) = _fit(img, c[idx], offsets, P)
            det = 4.0 * a * cc - b * b
            saddle = det < 0
            safe = np.where(saddle, det, -1.0)
            step = np.stack([-(2.0 * cc * d - b * e) / safe, -(2.0 * a * e - b * d) / safe], axis=1)
            good = inside & saddle & np.isfinite(step).all(1)
            c[idx[good]] += step[good]
            far = np.linalg.norm(c[idx] - q0[sel][idx], axis=1) > r
            live[idx[~good | far]] = False
            settled[idx[good]] = np.abs(step[good]).max(axis=1) < tol_px
        q[sel] = c
        ok[sel] = live & settled
    return q, ok
