"""A ranging run: frames in, results.jsonl (and annotated pictures) out, a summary back.

The I/O loop behind ``estimate run`` (docs/estimator.md): one JSON object per
frame, progress on stderr, per-frame latency for live sources.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

from calib.errors import InputError
from estimator.annotate import AnnotationWriter, annotate_frame
from estimator.pipeline import Estimator

__all__ = ["run_frames"]


class _Progress:
    """One line on stderr, rewritten as frames go by."""

    def __init__(self, live: bool) -> None:
        self.start = time.perf_counter()
        self.live = live

    def __call__(self, n: int, dets: int, latency_ms: float) -> None:
        rate = n / max(time.perf_counter() - self.start, 1e-9)
        extra = f", latency {latency_ms:.0f} ms" if self.live else ""
        sys.stderr.write(f"\rranging: {n} frames, {dets} detections ({rate:.1f} frames/s{extra})")
        sys.stderr.flush()


def run_frames(est: Estimator, frames, out: Path, annotate: str | None = None) -> dict:
    """Range every frame of ``frames`` (``estimator.sources.Frame``), write results (JSON lines) to ``out``.

    Unreadable frames, and frames that do not fit the calibration, are
    skipped and reported; live frames are flushed as they are written.
    Returns the run's summary (frames, detections, skipped, timings).
    """
    out.parent.mkdir(parents=True, exist_ok=True)
    writer = AnnotationWriter(annotate) if annotate else None
    n = n_det = 0
    skipped = []
    latencies = []
    live = False
    progress = None
    t_start = time.perf_counter()
    with open(out, "w") as f:
        for fr in frames:
            live = live or fr.live
            progress = progress or _Progress(live)
            if fr.image is None:
                skipped.append({"frame": fr.index, "source": fr.source, "reason": fr.problem})
                sys.stderr.write(f"\nskipped {fr.source}: {fr.problem}\n")
                continue
            t0 = time.perf_counter()
            try:
                dets, warnings = est.process(fr.image)
            except ValueError as exc:  # a frame that does not fit the calibration
                skipped.append({"frame": fr.index, "source": fr.source, "reason": str(exc)})
                sys.stderr.write(f"\nskipped {fr.source}: {exc}\n")
                continue
            dt = time.perf_counter() - t0
            latencies.append(dt)
            record = {"frame": fr.index, "source": fr.source, "time_s": fr.time_s, "detections": dets,
                      "warnings": warnings}
            f.write(json.dumps(record, allow_nan=False) + "\n")
            if live:
                f.flush()
            if writer is not None:
                writer.write(fr.source, annotate_frame(fr.image, dets, warnings))
            n += 1
            n_det += len(dets)
            progress(n + len(skipped), n_det, dt * 1e3)
    if writer is not None:
        writer.close()
    if progress is not None:
        sys.stderr.write("\n")
    wall = time.perf_counter() - t_start
    lat = sorted(latencies)
    timings = {"wall_s": round(wall, 3), "frames_per_s": round(n / wall, 2) if wall > 0 else None,
               "process_ms_median": round(1e3 * lat[len(lat) // 2], 2) if lat else None,
               "process_ms_max": round(1e3 * lat[-1], 2) if lat else None}
    if n == 0 and not skipped:
        raise InputError("no frames were read from the inputs")
    return {"frames": n, "detections": n_det, "skipped_frames": len(skipped), "skipped": skipped[:50],
            "live": live, "timings": timings}
