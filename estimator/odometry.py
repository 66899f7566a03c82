"""The camera train's own motion along its track, from odometry (issue 18, item 2).

Stage: beside the frames (where the camera is when each frame was taken); pure but for
``read_odometry``, which parses a file. An odometry file holds samples of time and either the
chainage of the camera train on the track ``--at`` names (``chainage_m``), or its speed along
that track (``speed_mps``, positive towards increasing chainage; the chainage then runs from
``--at``'s at the first sample, integrated by the trapezoid rule); optionally each sample's
``chainage_sigma_m``. Two formats, told apart by the suffix:

- JSON lines (``.jsonl``, ``.json``): one object a line, ``{"time_s": 12.04, "chainage_m": 80.3}``;
- CSV (``.csv``): a header row naming the columns, then one sample a row.

The odometry clock may run apart from the video's: a frame at video time ``t`` reads the
odometry at ``t + clock_offset_s``. The chainage's sigma is the sample's (or the run's
``chainage_sigma_m``), and for integrated speed grows by ``DRIFT_SHARE`` of the distance run
(a wheel's slip and wear).

What a file cannot mean is refused when it is read (``InputError``, naming the file, line and
field): no samples, a missing column, a value that is not a number, time that does not increase.
What a run can go on through makes the frames there have no fix: ``Odometry.at`` returns the
reason instead (``estimate run`` then decides those frames' zones ``unknown`` with it; never a
guess): a sample that is NaN or infinite, a step implying a speed over ``MAX_SPEED_MPS``, a gap
between samples longer than ``max_gap_s``, a frame before the first sample or after the last.
"""

from __future__ import annotations

import csv
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from calib.errors import InputError

__all__ = ["MAX_SPEED_MPS", "DRIFT_SHARE", "Fix", "Odometry", "parse_odometry", "read_odometry"]

MAX_SPEED_MPS = 40.0  # faster than any metro train runs (144 km/h): a step implying more is a fault
DRIFT_SHARE = 0.01  # integrated speed: the chainage's sigma grows by this share of the distance run
MAX_GAP_S = 0.5  # samples further apart than this leave the frames between them without a fix


@dataclass(frozen=True)
class Fix:
    """Where the camera train is at one moment: its chainage on its track, that chainage's sigma, its speed."""

    chainage_m: float
    chainage_sigma_m: float
    speed_mps: float


@dataclass(frozen=True)
class Odometry:
    """Samples of the camera train's chainage in time, each interval between two samples usable or not.

    ``bad[k]``: why the interval from sample ``k`` to ``k + 1`` cannot be read (None: it can).
    """

    time_s: np.ndarray
    chainage_m: np.ndarray
    sigma_m: np.ndarray
    bad: tuple
    clock_offset_s: float = 0.0
    source: str = "odometry"

    def at(self, video_time_s: float) -> Fix | str:
        """The fix at a frame's time (video clock), or why there is none."""
        t = video_time_s + self.clock_offset_s
        ts = self.time_s
        if t < ts[0] or t > ts[-1]:
            return (f"{self.source}: no sample at {t:.3f} s (odometry time; its samples run from {ts[0]:g} to "
                    f"{ts[-1]:g} s)")
        if len(ts) == 1:
            return Fix(float(self.chainage_m[0]), float(self.sigma_m[0]), 0.0)
        k = min(int(np.searchsorted(ts, t, side="right")) - 1, len(ts) - 2)
        if self.bad[k] is not None:
            return f"{self.source}: {self.bad[k]}"
        w = (t - ts[k]) / (ts[k + 1] - ts[k])
        s = (1 - w) * self.chainage_m[k] + w * self.chainage_m[k + 1]
        sigma = max(self.sigma_m[k], self.sigma_m[k + 1])
        v = (self.chainage_m[k + 1] - self.chainage_m[k]) / (ts[k + 1] - ts[k])
        return Fix(float(s), float(sigma), float(v))


def parse_odometry(rows: list[dict], source: str, start_chainage_m: float, chainage_sigma_m: float,
                   clock_offset_s: float = 0.0, max_gap_s: float = MAX_GAP_S) -> Odometry:
    """The odometry of ``rows`` (``{"line": n, "time_s", "chainage_m" | "speed_mps", ["chainage_sigma_m"]}``,
    numbers or NaN; ``line``: where in ``source`` each came from). Raises ``InputError`` for what cannot mean
    anything (see the module docstring)."""
    if not rows:
        raise InputError(f"{source}: no odometry samples in it")
    kind = "chainage_m" if "chainage_m" in rows[0] else "speed_mps" if "speed_mps" in rows[0] else None
    if kind is None or "time_s" not in rows[0]:
        raise InputError(f"{source}: line {rows[0]['line']}: time_s and chainage_m or speed_mps: expected, got "
                         f"{', '.join(k for k in rows[0] if k != 'line') or 'nothing'}")
    for r in rows:
        for key in ("time_s", kind):
            if key not in r:
                raise InputError(f"{source}: line {r['line']}: {key}: missing")
    t = np.array([r["time_s"] for r in rows], np.float64)
    value = np.array([r[kind] for r in rows], np.float64)
    sig = np.array([r.get("chainage_sigma_m", chainage_sigma_m) for r in rows], np.float64)
    if not np.all(np.isfinite(t)):
        k = int(np.flatnonzero(~np.isfinite(t))[0])
        raise InputError(f"{source}: line {rows[k]['line']}: time_s: not a finite number")
    back = np.flatnonzero(np.diff(t) <= 0)
    if len(back):
        k = int(back[0]) + 1
        raise InputError(f"{source}: line {rows[k]['line']}: time_s: {t[k]:g} s does not come after {t[k - 1]:g} s "
                         "(time runs backwards or stands)")
    ok = np.isfinite(value) & np.isfinite(sig) & (sig >= 0)
    if kind == "speed_mps":
        speed = np.where(ok, value, 0.0)
        steps = np.diff(t) * (speed[1:] + speed[:-1]) / 2
        chainage = start_chainage_m + np.concatenate([[0.0], np.cumsum(steps)])
        run = np.concatenate([[0.0], np.cumsum(np.abs(steps))])
        sig = np.where(ok, sig, 0.0) + DRIFT_SHARE * run
    else:
        chainage = value
    bad = []
    for k in range(len(t) - 1):
        dt = t[k + 1] - t[k]
        why = None
        for j in (k, k + 1):
            if not ok[j]:
                why = f"line {rows[j]['line']}: {kind} or its sigma is not a finite number"
        if why is None and kind == "speed_mps":
            fast = max(abs(value[k]), abs(value[k + 1]))
            if fast > MAX_SPEED_MPS:
                why = f"line {rows[k + 1]['line']}: a speed of {fast:.1f} m/s (more than {MAX_SPEED_MPS:g})"
        if why is None and kind == "chainage_m" and abs(chainage[k + 1] - chainage[k]) / dt > MAX_SPEED_MPS:
            why = (f"line {rows[k + 1]['line']}: the chainage moves {abs(chainage[k + 1] - chainage[k]):.1f} m in "
                   f"{dt:.3f} s (more than {MAX_SPEED_MPS:g} m/s)")
        if why is None and dt > max_gap_s:
            why = f"a gap of {dt:.2f} s between samples at {t[k]:g} and {t[k + 1]:g} s (more than {max_gap_s:g} s)"
        bad.append(why)
    if kind == "speed_mps":  # a bad speed sample spoils the integral from there on
        spoiled = next((k for k, why in enumerate(bad) if why is not None and "finite" in why), None)
        if spoiled is not None:
            bad = bad[:spoiled] + [bad[spoiled]] * (len(bad) - spoiled)
    return Odometry(t, np.asarray(chainage, np.float64), sig, tuple(bad), clock_offset_s, source)


def _number(text: str, source: str, line: int, key: str) -> float:
    try:
        return float(text)
    except (TypeError, ValueError):
        raise InputError(f"{source}: line {line}: {key}: not a number ({text!r})") from None


def read_odometry(path: Path, start_chainage_m: float, chainage_sigma_m: float, clock_offset_s: float = 0.0,
                  max_gap_s: float = MAX_GAP_S) -> Odometry:
    """The odometry in ``path`` (JSON lines, or CSV by its ``.csv`` suffix); see ``parse_odometry``."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise InputError(f"{path}: cannot read the odometry ({exc.strerror or exc})") from None
    rows = []
    if path.suffix.lower() == ".csv":
        reader = csv.DictReader(text.splitlines())
        for n, row in enumerate(reader, start=2):
            rows.append({"line": n, **{k.strip(): _number(v, str(path), n, k.strip()) for k, v in row.items()
                                       if k is not None and v not in (None, "")}})
    else:
        for n, line in enumerate(text.splitlines(), start=1):
            if not line.strip():
                continue
            try:
                obj = json.loads(line)
            except json.JSONDecodeError as exc:
                raise InputError(f"{path}: line {n}: not a JSON object ({exc.msg})") from None
            if not isinstance(obj, dict):
                raise InputError(f"{path}: line {n}: not a JSON object")
            rows.append({"line": n, **{k: float("nan") if v is None else _number(v, str(path), n, k)
                                       for k, v in obj.items()}})
    return parse_odometry(rows, str(path), start_chainage_m, chainage_sigma_m, clock_offset_s, max_gap_s)
