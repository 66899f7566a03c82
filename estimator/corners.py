"""How far rounded window corners pull a band's measured edges inwards.

Pure (numpy and scipy). A side window's upper and lower edges are straight
only between its rounded corners. Near a corner the glass starts lower (at
the top) by ``r - sqrt(r^2 - (r - e)^2)``, ``e`` the distance from the
window's side. Where a window is many pixels wide, the columns near its
sides are outliers to the edge line and the robust fit drops them. Where it
is a pixel or two wide (far range, grazing view), the lens blur mixes every
column's profile across the whole window, corners included: both edges move
inwards by up to the corners' area over the window width (5 mm for a 1.2 m
window with 0.12 m corners), and the range comes out long by that share of
the window height (1.3 %, a metre at 75 m).

``edge_cut_m`` predicts that shift for each column by the same measurement
the estimator makes (``estimator.edges.fit_steps`` on the column's profile),
from the stock's window layout, where the columns fall on it, and the blur.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.special import ndtr

from estimator.edges import HALF_WINDOW, fit_steps

__all__ = ["WindowLayout", "corner_cut_m", "edge_cut_m", "window_phase_m"]

_SUBSAMPLES = 15  # points across the horizontal blur footprint of one column


@dataclass(frozen=True)
class WindowLayout:
    """Windows along a band: width, centre-to-centre pitch and corner radius, in metres."""

    width_m: float
    pitch_m: float
    corner_radius_m: float


def corner_cut_m(e_m: np.ndarray, radius_m: float) -> np.ndarray:
    """Inward offset of a window's top (or bottom) edge at distance ``e_m`` from its side."""
    e = np.clip(np.asarray(e_m, np.float64), 0.0, radius_m)
    return radius_m - np.sqrt(np.maximum(radius_m**2 - (radius_m - e) ** 2, 0.0))


_MAX_SUBSAMPLES = 241


def _grid(m_per_px, blur_px, layout: WindowLayout) -> np.ndarray:
    """Sub-sample offsets (in sigmas) across a column's blur: fine enough to resolve the corners."""
    span_m = 6.0 * float(np.max(m_per_px * blur_px))
    k = int(np.clip(span_m / (layout.corner_radius_m / 3.0), _SUBSAMPLES, _MAX_SUBSAMPLES)) | 1
    return np.linspace(-3.0, 3.0, k)


def _footprint(s_m, m_per_px, blur_px, layout: WindowLayout, phase_m, grid):
    """Glass flags (N, K) and distance from the window side of a column's blur footprint.

    ``blur_px`` and ``phase_m`` are per column (N,), ``grid`` the sub-sample offsets in sigmas.
    """
    x = s_m[:, None] + (m_per_px * blur_px)[:, None] * grid[None, :]
    pos = np.mod(x - phase_m[:, None], layout.pitch_m)
    return pos < layout.width_m, np.minimum(pos, layout.width_m - pos)


def window_phase_m(s_m, level, layout: WindowLayout) -> float:
    """Where the windows start along the band (modulo the pitch): the layout that best explains ``level``.

    ``s_m (N,)`` columns' positions along the band, ``level (N,)`` their
    brightness at mid-height. The windows repeat with the pitch, so the phase
    of the brightness's component at that period puts the windows' centres
    (a symmetric blur does not move it).
    """
    lv = np.asarray(level, np.float64)
    z = np.sum((lv - lv.mean()) * np.exp(-2j * np.pi * np.asarray(s_m, np.float64) / layout.pitch_m))
    centre = (-np.angle(z) / (2 * np.pi)) * layout.pitch_m
    return float(np.mod(centre - layout.width_m / 2, layout.pitch_m))


def edge_cut_m(s_m, m_per_px, px_per_m, blur_px, layout: WindowLayout, phase_m) -> np.ndarray:
    """Predicted inward shift (metres on the target, (N,)) of the measured edge at each column.

    Parameters
    ----------
    s_m : (N,)
        Position of each column along the band (metres, same origin as ``phase_m``).
    m_per_px : (N,)
        Metres along the band per image column there.
    px_per_m : (N,)
        Image pixels per metre of window height there.
    blur_px : float or (N,)
        An edge's blur in pixels (the Gaussian sigma the step fit measures on
        straight edges: lens and pixel together).
    layout, phase_m
        The stock's windows and where they start (``window_phase_m``; float or (N,)).

    NaN where a column's footprint holds no glass.
    """
    s_m = np.asarray(s_m, np.float64)
    n = len(s_m)
    out = np.zeros(n)
    if layout.corner_radius_m <= 0 or not n:
        return out
    m_per_px, px_per_m, blur_px, phase_m = (np.broadcast_to(np.asarray(a, np.float64), (n,))
                                             for a in (m_per_px, px_per_m, blur_px, phase_m))
    # only columns whose blur footprint reaches a corner zone (or a window's side) are pulled
    reach = 3.0 * blur_px * m_per_px + layout.corner_radius_m
    pos = np.mod(s_m - phase_m, layout.pitch_m)
    near = (np.minimum(pos, layout.width_m - pos) < reach) | (pos > layout.width_m - reach)
    if near.any():
        out[near] = _pulls(s_m[near], m_per_px[near], px_per_m[near], blur_px[near], layout, phase_m[near])
    return out


_CUT_STEP_PX = 0.02  # the model profile sums the sub-samples' steps in bins of this many pixels of pull
_CUT_MAX_PX = HALF_WINDOW + 2.0  # pulled further, a sub-sample is dark all across the profile


def _pulls(s_m, m_per_px, px_per_m, blur_px, layout: WindowLayout, phase_m) -> np.ndarray:
    grid = _grid(m_per_px, blur_px, layout)
    glass, e = _footprint(s_m, m_per_px, blur_px, layout, phase_m, grid)
    n, K = glass.shape
    cut_px = np.minimum(corner_cut_m(e, layout.corner_radius_m) * px_per_m[:, None], _CUT_MAX_PX)
    wg = np.exp(-0.5 * grid**2)[None, :] * glass
    total = wg.sum(axis=1)
    # each column's profile is the blur-weighted sum of its glass sub-samples' steps, each pulled
    # in by its corner cut: sum the weights per cut bin, then one step per bin
    B = int(np.ceil(_CUT_MAX_PX / _CUT_STEP_PX)) + 1
    bins = np.rint(cut_px / _CUT_STEP_PX).astype(np.int64)
    W = np.bincount((np.arange(n)[:, None] * B + bins).ravel(), weights=wg.ravel(), minlength=n * B).reshape(n, B)
    used = np.flatnonzero(W.any(axis=0))
    k = np.arange(2 * HALF_WINDOW + 1, dtype=np.float64)
    prof = np.empty((n, len(k)))
    for blur in np.unique(blur_px):  # dark outside, bright inside; the straight edge at the profile's centre
        rows = blur_px == blur
        steps = ndtr((k[None, :] - HALF_WINDOW - used[:, None] * _CUT_STEP_PX) / blur)
        prof[rows] = W[np.ix_(rows, used)] @ steps
    prof /= np.maximum(total, 1e-12)[:, None]
    c, _, _, _ = fit_steps(prof, np.full(n, float(HALF_WINDOW)), iterations=3)  # noise-free: converges fast
    return np.where(total > 1e-6, (c - HALF_WINDOW) / px_per_m, np.nan)
