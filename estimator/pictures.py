"""Pictures of a run (issue 18, item 6): its tracks over time and its zones' decisions as a timeline.

Stage: reads what the stages wrote (the results records), after them; matplotlib (the Agg
backend: no display). ``track_series`` and ``zone_spans`` are the pure part (what is drawn);
``write_run_pictures`` draws it:

- ``tracks.png``: each track's range from the camera and its side's lateral offset from its
  line track over time, with 2-sigma bands (tentative stretches drawn thin and dashed);
- ``zones.png``: one row per zone, its decisions over time in the product's colours
  (occupied red, clear green, unknown amber).

Frames without a time are drawn at their frame number (the axis says which).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

__all__ = ["ZONE_COLOURS", "track_series", "zone_spans", "write_run_pictures"]

ZONE_COLOURS = {"occupied": "#e02828", "clear": "#3cbe3c", "unknown": "#f0aa00"}


def _clock(records: list[dict]) -> tuple[list[float], str]:
    """Each record's place on the time axis: its time, or (when any record has none) its frame number."""
    if records and all(r.get("time_s") is not None for r in records):
        return [float(r["time_s"]) for r in records], "time (s)"
    return [float(r.get("frame", i)) for i, r in enumerate(records)], "frame"


def track_series(records: list[dict]) -> dict[int, dict[str, np.ndarray]]:
    """Per track id, over the frames it lived in: ``t``, ``range_m``, ``range_sigma_m``, ``lateral_m``,
    ``lateral_sigma_m``, ``confirmed`` (arrays; a track record without a range has NaN there)."""
    clock, _ = _clock(records)
    rows: dict[int, list] = {}
    for t, rec in zip(clock, records):
        for tr in rec.get("tracks") or ():
            rows.setdefault(tr["id"], []).append((t, tr.get("range_m", np.nan), tr.get("range_sigma_m", np.nan),
                                                  tr["lateral_m"], tr["lateral_sigma_m"], tr["confirmed"]))
    keys = ("t", "range_m", "range_sigma_m", "lateral_m", "lateral_sigma_m", "confirmed")
    return {tid: {k: np.array(col, dtype=bool if k == "confirmed" else np.float64) for k, col in zip(keys, zip(*r))}
            for tid, r in rows.items()}


def zone_spans(records: list[dict]) -> dict[str, list[tuple[float, float, str]]]:
    """Per zone, its decisions as ``(start, end, state)`` spans on the time axis: a state holds from its first
    frame to the next change (the last one to one frame interval past the last frame)."""
    clock, _ = _clock(records)
    step = float(np.median(np.diff(clock))) if len(clock) > 1 else 1.0
    out: dict[str, list[tuple[float, float, str]]] = {}
    for t, rec in zip(clock, records):
        for z in rec.get("zones") or ():
            spans = out.setdefault(z["zone"], [])
            if spans and spans[-1][2] == z["state"]:
                continue
            if spans:
                spans[-1] = (spans[-1][0], t, spans[-1][2])
            spans.append((t, t, z["state"]))
    end = (clock[-1] + step) if clock else 0.0
    return {zone: [*spans[:-1], (spans[-1][0], end, spans[-1][2])] for zone, spans in out.items()}


def write_run_pictures(records: list[dict], out_dir: Path) -> list[Path]:
    """``tracks.png`` (when the run has tracks) and ``zones.png`` (when it has zones) in ``out_dir``; their paths."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir.mkdir(parents=True, exist_ok=True)
    _, axis_name = _clock(records)
    written = []
    series = track_series(records)
    if series:
        fig, (ax_r, ax_l) = plt.subplots(2, 1, figsize=(10, 7), sharex=True)
        for k, (tid, s) in enumerate(sorted(series.items())):
            colour = f"C{k % 10}"
            for ax, key in ((ax_r, "range_m"), (ax_l, "lateral_m")):
                mid, sig = s[key], s[key.replace("_m", "_sigma_m")]
                conf = s["confirmed"]
                ax.fill_between(s["t"], mid - 2 * sig, mid + 2 * sig, where=conf, color=colour, alpha=0.2, lw=0)
                ax.plot(s["t"], np.where(conf, mid, np.nan), color=colour, lw=1.5, label=f"track {tid}")
                # the tentative stretch runs on to the first confirmed point (no gap between the two)
                tentative = ~conf | np.r_[False, ~conf[:-1]]
                ax.plot(s["t"], np.where(tentative, mid, np.nan), color=colour, lw=0.8, ls="--")
        ax_r.set_ylabel("range (m)")
        ax_l.set_ylabel("lateral offset of the side (m)")
        ax_l.set_xlabel(axis_name)
        ax_r.set_title("tracks: range and lateral offset, 2-sigma bands (dashed: not yet confirmed)")
        if len(series) <= 12:
            ax_r.legend(fontsize=7, ncol=4)
        for ax in (ax_r, ax_l):
            ax.grid(alpha=0.3)
        fig.tight_layout()
        written.append(out_dir / "tracks.png")
        fig.savefig(written[-1], dpi=100)
        plt.close(fig)
    spans = zone_spans(records)
    if spans:
        fig, ax = plt.subplots(figsize=(10, 0.6 * len(spans) + 1.4))
        for row, (zone, zs) in enumerate(spans.items()):
            for a, b, state in zs:
                ax.barh(row, b - a, left=a, height=0.7, color=ZONE_COLOURS[state], lw=0)
        ax.set_yticks(range(len(spans)), list(spans))
        ax.invert_yaxis()
        ax.set_xlabel(axis_name)
        ax.set_title("zone decisions")
        handles = [plt.Rectangle((0, 0), 1, 1, color=c) for c in ZONE_COLOURS.values()]
        ax.legend(handles, list(ZONE_COLOURS), fontsize=7, ncol=3, loc="upper right", bbox_to_anchor=(1, 1.25 + 0.1 / len(spans)))
        fig.tight_layout()
        written.append(out_dir / "zones.png")
        fig.savefig(written[-1], dpi=100)
        plt.close(fig)
    return written
