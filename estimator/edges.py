"""Sub-pixel window-band edges, located on the image along the world-vertical direction.

For every image column of a band, the band's upper and lower edges are found
near the rows the segmenter's mask gives (the mask only says where to look):
the intensity profile is sampled at one-pixel steps along the analytic
vertical direction through the coarse edge, linearized through the camera's
tone curve, and fitted with a blurred step ``a + b Phi((k - c) / s)``. The
step's centre ``c`` is the edge: for a symmetric blur (lens and pixel area)
it is where the linear intensity is half way between the two sides, which a
gradient maximum on gamma-encoded pixels is not (that is biased towards the
dark side by a third of a pixel here).

Columns whose profile is not a window edge are marked: too little contrast
(the dark body between windows), saturated (glare), or off the image.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from scipy.special import ndtr

__all__ = ["EdgeSamples", "band_columns", "fit_steps", "linearize_lut", "locate_edges"]

_SQRT_2PI = np.sqrt(2 * np.pi)
HALF_WINDOW = 5  # profile samples each side of the coarse edge
FIT_HALF_WIDTH = 3.5  # samples used by the step fit, each side of its centre
SATURATED = 250  # 8-bit level at which a profile counts as clipped


@dataclass(frozen=True)
class EdgeSamples:
    """Edges of one band along its columns (all arrays (N,) for N columns).

    Attributes
    ----------
    u : float
        Image column of the coarse edge (integer values).
    v_top, v_bottom : float
        Sub-pixel rows of the upper and lower edge on that column's vertical
        line (distorted pixels); NaN where not found.
    u_top, u_bottom : float
        Columns of those edge points (the vertical direction is not exactly
        an image column).
    level_mid : float
        Linear intensity at the band's mid-height (window or gap).
    ok_top, ok_bottom : bool
        The edge is a window edge: contrasted, unclipped, inside the image.
    blur_top, blur_bottom : float
        The fitted step's width (Gaussian sigma, pixels).
    """

    u: np.ndarray
    v_top: np.ndarray
    v_bottom: np.ndarray
    u_top: np.ndarray
    u_bottom: np.ndarray
    level_mid: np.ndarray
    ok_top: np.ndarray
    ok_bottom: np.ndarray
    blur_top: np.ndarray
    blur_bottom: np.ndarray


def linearize_lut(gamma: float) -> np.ndarray:
    """(256,) float32 table: 8-bit pixel value -> linear intensity in [0, 1]."""
    return ((np.arange(256, dtype=np.float64) / 255.0) ** gamma).astype(np.float32)


def band_columns(mask: np.ndarray):
    """Per column of a band mask (H, W) bool: columns with pixels, their first and last row."""
    has = mask.any(axis=0)
    cols = np.flatnonzero(has)
    top = mask.argmax(axis=0)[cols]
    bottom = mask.shape[0] - 1 - mask[::-1].argmax(axis=0)[cols]
    return cols, top.astype(np.float64), bottom.astype(np.float64)


def fit_steps(profiles: np.ndarray, c0: np.ndarray, *, iterations: int = 5, valid: np.ndarray | None = None):
    """Fit ``a + b Phi((k - c) / s)`` to each row of ``profiles (N, K)`` (k = 0..K-1).

    Only samples within ``FIT_HALF_WIDTH`` of the current centre count, and
    only ``valid (N, K)`` ones when given (samples off the image).
    Returns ``(c, b, s, rms)`` each (N,); c NaN where the fit failed.
    """
    n, K = profiles.shape
    k = np.arange(K, dtype=np.float64)[None, :]
    ok = np.ones((n, K), bool) if valid is None else np.asarray(valid, bool)
    p = np.where(ok, profiles.astype(np.float64), 0.0)
    c = c0.astype(np.float64).copy()
    s = np.full(n, 0.9)
    lo = np.argmax(ok, axis=1)  # first and last valid samples start the levels
    hi = K - 1 - np.argmax(ok[:, ::-1], axis=1)
    rows = np.arange(n)
    a = 0.5 * (p[rows, lo] + p[rows, np.minimum(lo + 1, hi)])
    b = 0.5 * (p[rows, hi] + p[rows, np.maximum(hi - 1, lo)]) - a
    eye = 1e-9 * np.eye(4)
    J = np.empty((n, 4, K))  # the Jacobian's rows, filled in place each iteration
    for _ in range(iterations):
        kc = k - c[:, None]
        w = ((np.abs(kc) <= FIT_HALF_WIDTH) & ok).astype(np.float64)
        z = kc / s[:, None]
        Phi = ndtr(z)
        r = (p - a[:, None] - b[:, None] * Phi) * w
        g = (-b / s / _SQRT_2PI)[:, None] * np.exp(-0.5 * z * z) * w
        J[:, 0] = w
        np.multiply(Phi, w, out=J[:, 1])
        J[:, 2] = g
        np.multiply(g, z, out=J[:, 3])
        JtJ = J @ J.transpose(0, 2, 1) + eye
        Jtr = J @ r[:, :, None]
        try:
            step = np.linalg.solve(JtJ, Jtr)[..., 0]
        except np.linalg.LinAlgError:
            step = np.zeros((n, 4))
        a, b, c = a + step[:, 0], b + step[:, 1], c + np.clip(step[:, 2], -1.0, 1.0)
        s = np.clip(s + np.clip(step[:, 3], -0.3, 0.3), 0.35, 3.0)
    kc = k - c[:, None]
    w = (np.abs(kc) <= FIT_HALF_WIDTH) & ok
    model = a[:, None] + b[:, None] * ndtr(kc / s[:, None])
    rms = np.sqrt(np.sum(((p - model) * w) ** 2, axis=1) / np.maximum(w.sum(axis=1), 1))
    # an edge needs two samples each side of it
    dark = np.sum(ok & (kc < 0) & (kc >= -FIT_HALF_WIDTH), axis=1)
    bright = np.sum(ok & (kc > 0) & (kc <= FIT_HALF_WIDTH), axis=1)
    bad = ~np.isfinite(c) | (c < 1.0) | (c > K - 2.0) | (dark < 2) | (bright < 2)
    return np.where(bad, np.nan, c), b, s, rms


def _profiles(lin: np.ndarray, u: np.ndarray, v0: np.ndarray, slope: np.ndarray, half: int = HALF_WINDOW):
    """Profiles along lines ``(u + slope t, v0 + t)``, t = -half..half (bilinear)."""
    t = np.arange(-half, half + 1, dtype=np.float32)[None, :]
    map_v = (np.rint(v0)[:, None] + t).astype(np.float32)
    map_u = (u[:, None] + slope[:, None] * (map_v - v0[:, None])).astype(np.float32)
    prof = cv2.remap(lin, map_u, map_v, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=np.nan)
    return prof, map_u, map_v


def _search(lin: np.ndarray, u: np.ndarray, v0: np.ndarray, slope: np.ndarray, sign: float, search_px: int) -> np.ndarray:
    """Coarse rows moved to the strongest outside -> inside rise within ``search_px`` of the given ones.

    For masks that are coarser than the step fit's window (a network's
    low-resolution output): the fit then starts at the edge, not near it.
    """
    p, _, _ = _profiles(lin, u, v0, slope, half=search_px)  # NaN off the image
    if sign < 0:
        p = p[:, ::-1]
    rise = np.full(p.shape, -np.inf)
    rise[:, 1:-1] = p[:, 2:] - p[:, :-2]  # central difference, dark outside -> bright inside
    rise = np.where(np.isfinite(rise), rise, -np.inf)
    k = np.argmax(rise, axis=1) - search_px
    moved = np.rint(v0) + (k if sign > 0 else -k)
    return np.where(np.isfinite(rise.max(axis=1)), moved, v0)


def locate_edges(lin: np.ndarray, raw_max: np.ndarray, u, top, bottom, slope, *, min_contrast: float,
                 search_px: int = 0) -> EdgeSamples:
    """Sub-pixel upper and lower edges of a band, one per column.

    Parameters
    ----------
    lin : (H, W) float32
        Linear intensity of the frame (or of a region of it: coordinates are
        then that region's).
    raw_max : (H, W) uint8
        The brightest 8-bit channel, for the saturation test.
    u, top, bottom : (N,) float
        Columns and the coarse rows of the upper and lower edge on each.
    slope : (N,) float
        du/dv of the vertical direction at each column.
    min_contrast : float
        Linear step height below which a profile is not a window edge.
    search_px : int
        How far the true edge may be from the coarse rows (the segmenter's
        precision); beyond the step fit's own window, the strongest rise
        within it starts the fit.
    """
    H, W = lin.shape
    u = np.asarray(u, np.float64)
    if search_px > HALF_WINDOW - 2:
        top = _search(lin, u, np.asarray(top, np.float64), slope, 1.0, search_px)
        bottom = _search(lin, u, np.asarray(bottom, np.float64), slope, -1.0, search_px)
    # both edges' profiles, made dark -> bright (outside -> inside the band), fitted in one pass
    parts = []
    for v0, sign in ((np.asarray(top, np.float64), 1.0), (np.asarray(bottom, np.float64), -1.0)):
        prof, mu, mv = _profiles(lin, u, v0, slope)
        valid = np.isfinite(prof)
        p = np.where(valid, prof, 0.0)
        if sign < 0:
            p, valid = p[:, ::-1], valid[:, ::-1]
        parts.append((v0, sign, p, valid, mu, mv))
    p = np.concatenate([x[2] for x in parts])
    valid = np.concatenate([x[3] for x in parts])
    finite = valid[:, HALF_WINDOW:].all(axis=1) & (valid.sum(axis=1) >= HALF_WINDOW + 3)  # off-image only outside
    lo = np.argmax(valid, axis=1)  # the first on-image sample
    dark_idx = np.minimum(lo[:, None] + np.arange(3)[None, :], p.shape[1] - 1)
    mid = 0.5 * (np.take_along_axis(p, dark_idx, axis=1).mean(axis=1) + p[:, -3:].mean(axis=1))
    # the crossing of the half level nearest the centre starts the fit
    above = (p >= mid[:, None]) & valid
    first = np.argmax(above, axis=1).astype(np.float64)
    c0 = np.clip(first - 0.5, 1.0, p.shape[1] - 2.0)
    c_all, b_all, s_all, rms_all = fit_steps(p, c0, valid=valid)
    good_all = finite & np.isfinite(c_all) & (b_all >= min_contrast) & (s_all < 2.5) & (rms_all < 0.25 * np.maximum(b_all, 1e-6))
    n = len(u)
    out = {}
    for k, (name, (v0, sign, _, _, mu, mv)) in enumerate(zip(("top", "bottom"), parts)):
        sl = slice(k * n, (k + 1) * n)
        c, s_fit = c_all[sl], s_all[sl]
        raw = cv2.remap(raw_max, mu, mv, cv2.INTER_NEAREST, borderMode=cv2.BORDER_CONSTANT, borderValue=0)
        clipped = raw.max(axis=1) >= SATURATED
        t = (c - HALF_WINDOW) if sign > 0 else (HALF_WINDOW - c)
        v = np.rint(v0) + t
        ok = good_all[sl] & ~clipped & (v >= 1.0) & (v <= H - 2.0)
        out[name] = (v, u + slope * (v - v0), ok, s_fit)
    vm = np.clip(np.rint((np.asarray(top) + np.asarray(bottom)) / 2), 0, H - 1).astype(int)
    um = np.clip(np.rint(u), 0, W - 1).astype(int)
    return EdgeSamples(u=u, v_top=out["top"][0], v_bottom=out["bottom"][0], u_top=out["top"][1],
                       u_bottom=out["bottom"][1], level_mid=lin[vm, um], ok_top=out["top"][2],
                       ok_bottom=out["bottom"][2], blur_top=out["top"][3], blur_bottom=out["bottom"][3])
