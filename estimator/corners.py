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

_SUBSAMPLES = 41  # points across the horizontal blur footprint of one column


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


def _footprint(s_m, m_per_px, blur_px, layout: WindowLayout, phase_m):
    """Sub-sample weights (N, K), glass flags and distance from the window side, per column."""
    sigma = blur_px
    t = np.linspace(-3.5, 3.5, _SUBSAMPLES)[None, :] * np.asarray(sigma).reshape(-1, 1)
    w = np.exp(-0.5 * (t / np.asarray(sigma).reshape(-1, 1)) ** 2)
    x = np.asarray(s_m)[:, None] + np.asarray(m_per_px)[:, None] * t
    pos = np.mod(x - phase_m, layout.pitch_m)
    glass = pos < layout.width_m
    e = np.minimum(pos, layout.width_m - pos)
    return w, glass, e


def window_phase_m(s_m, level, m_per_px, blur_px, layout: WindowLayout, steps: int = 48) -> float:
    """Where the windows start along the band (modulo the pitch): the layout that best explains ``level``.

    ``s_m (N,)`` columns' positions along the band, ``level (N,)`` their
    brightness at mid-height; the model is the share of each column's blur
    footprint that falls on glass.
    """
    lv = np.asarray(level, np.float64)
    lv = lv - lv.mean()
    best, best_score = 0.0, -np.inf
    for phase in np.arange(steps) * layout.pitch_m / steps:
        w, glass, _ = _footprint(s_m, m_per_px, blur_px, layout, phase)
        model = (w * glass).sum(axis=1) / w.sum(axis=1)
        model = model - model.mean()
        score = float(model @ lv) / max(float(np.linalg.norm(model)), 1e-12)
        if score > best_score:
            best, best_score = phase, score
    return float(best)


def edge_cut_m(s_m, m_per_px, px_per_m, blur_px, layout: WindowLayout, phase_m: float) -> np.ndarray:
    """Predicted inward shift (metres on the target, (N,)) of the measured edge at each column.

    Parameters
    ----------
    s_m : (N,)
        Position of each column along the band (metres, same origin as ``phase_m``).
    m_per_px : (N,)
        Metres along the band per image column there.
    px_per_m : (N,)
        Image pixels per metre of window height there.
    blur_px : float
        An edge's blur in pixels (the Gaussian sigma the step fit measures on
        straight edges: lens and pixel together).
    layout, phase_m
        The stock's windows and where they start (``window_phase_m``).

    NaN where a column's footprint holds no glass.
    """
    if layout.corner_radius_m <= 0:
        return np.zeros(len(np.atleast_1d(s_m)))
    w, glass, e = _footprint(s_m, m_per_px, blur_px, layout, phase_m)
    cut_px = corner_cut_m(e, layout.corner_radius_m) * np.asarray(px_per_m)[:, None]
    k = np.arange(2 * HALF_WINDOW + 1, dtype=np.float64)[None, None, :]
    # dark outside, bright inside; the straight edge at the profile's centre sample
    steps = ndtr((k - HALF_WINDOW - cut_px[..., None]) / blur_px)
    wg = w * glass
    total = wg.sum(axis=1)
    prof = (wg[..., None] * steps).sum(axis=1) / np.maximum(total, 1e-12)[:, None]
    c, _, _, _ = fit_steps(prof, np.full(len(prof), float(HALF_WINDOW)))
    shift_px = c - HALF_WINDOW
    return np.where(total > 1e-6, shift_px / np.asarray(px_per_m), np.nan)
