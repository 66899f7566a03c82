"""Which rolling stock a band belongs to, when the train may meet several.

Pure (numpy only). Range scales with the assumed window height, and so does
every along-track length measured on the band: at the range a candidate's
height implies, its windows must show that stock's width and spacing, and a
whole band its window count. Each cue that both the band and the catalogue
entry provide scores the candidate (Gaussian in the relative mismatch); the
scores are normalized into a confidence. Candidates of (nearly) the same
window height need no decision: the range is the same.
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace

import numpy as np

__all__ = ["DECISION_CONFIDENCE", "BandEvidence", "StockCandidate", "choose_stock"]

DECISION_CONFIDENCE = 0.8  # below this the band is undecided and every candidate is listed
_REL_TOL = 0.12  # relative mismatch of a length cue at one sigma
_SAME_HEIGHT = 0.005  # relative: heights this close give the same range


@dataclass(frozen=True)
class StockCandidate:
    stock_id: str
    window_height_m: float
    windows_per_car: int
    window_width_m: float | None = None
    window_pitch_m: float | None = None
    window_corner_radius_m: float | None = None
    window_bottom_above_rail_m: float | None = None
    body_width_m: float | None = None  # where its side lies beside its track (the lateral check with a line)
    car_length_m: float | None = None  # over couplers: a carriage's footprint along its track (zone decisions)
    # as-built tolerances (the catalogue's ``*_tol_m``; these defaults are the schema's)
    window_height_tol_m: float = 0.01
    window_bottom_above_rail_tol_m: float = 0.06
    window_width_tol_m: float = 0.02
    window_pitch_tol_m: float = 0.01
    window_corner_radius_tol_m: float = 0.02

    @property
    def band_length_m(self) -> float | None:
        """From the first window's outer edge to the last's (None without width and pitch)."""
        if self.window_width_m is None or self.window_pitch_m is None:
            return None
        return (self.windows_per_car - 1) * self.window_pitch_m + self.window_width_m

    @property
    def has_window_layout(self) -> bool:
        """Window width, pitch and corner radius all known (what the corner model needs)."""
        return bool(self.window_width_m and self.window_pitch_m and self.window_corner_radius_m)

    @classmethod
    def of(cls, stock_id: str, geometry) -> StockCandidate:
        """The candidate from any object with the catalogue's window fields (a ``RollingStock``, a rendered train).

        A field the object lacks (a rendered train has no tolerances) takes its default here. A
        catalogue entry's tolerances are the ones ranging allows (``RollingStock.tolerance_m``: at least
        the documented floor for a figure whose source is only "typical").
        """
        values = {f.name: getattr(geometry, f.name) for f in fields(cls) if f.name != "stock_id" and hasattr(geometry, f.name)}
        if hasattr(geometry, "tolerance_m"):
            values.update({k: geometry.tolerance_m(k[:-len("_tol_m")]) for k in values if k.endswith("_tol_m")})
        return cls(stock_id, **values)

    @classmethod
    def exact(cls, stock_id: str, geometry) -> StockCandidate:
        """The candidate of cars built exactly to ``geometry``'s figures (a rendered train): no tolerance
        of the figures a range scales with (window height, corner radius); the others as ``of`` gives."""
        return replace(cls.of(stock_id, geometry), window_height_tol_m=0.0, window_corner_radius_tol_m=0.0)

    def sigma_m(self, figure: str) -> float:
        """One sigma of a figure (e.g. ``"window_height"``): its tolerance read as a 95 % bound (two sigmas)."""
        return 0.5 * float(getattr(self, f"{figure}_tol_m"))


@dataclass(frozen=True)
class BandEvidence:
    """What the band shows, measured with an assumed window height of 1 m.

    Lengths scale with the true height: a candidate of height H predicts
    ``H * width_per_m`` etc. None: not measurable on this band.
    """

    window_width_per_m: float | None
    window_pitch_per_m: float | None
    windows: int | None  # counted on a band seen whole (not clipped), else None
    lone_run_width_per_m: float | None = None  # a band of one run of window columns, seen whole: its width
    length_per_m: float | None = None  # a band seen whole: from its first window's outer edge to its last's


def choose_stock(candidates: list[StockCandidate], evidence: BandEvidence):
    """``(best, confidence, scores)``: the chosen candidate, its confidence, all scores (sum 1)."""
    if len(candidates) == 1:
        return candidates[0], 1.0, [1.0]
    heights = np.array([c.window_height_m for c in candidates])
    if np.ptp(heights) <= _SAME_HEIGHT * heights.mean():
        return candidates[0], 1.0, [1.0 / len(candidates)] * len(candidates)
    logs = []
    for c in candidates:
        ll = 0.0
        for measured, expected in ((evidence.window_width_per_m, c.window_width_m),
                                   (evidence.window_pitch_per_m, c.window_pitch_m)):
            if measured is not None and expected is not None:
                ll += -0.5 * (np.log(measured * c.window_height_m / expected) / _REL_TOL) ** 2
        if evidence.windows is not None:
            ll += 0.0 if evidence.windows == c.windows_per_car else -0.5 * (abs(evidence.windows - c.windows_per_car) / 0.5) ** 2
        logs.append(ll)
    logs = np.array(logs)
    p = np.exp(logs - logs.max())
    p /= p.sum()
    best = int(np.argmax(p))
    return candidates[best], float(p[best]), p.tolist()
