"""`estimate`: range the target train's carriages in a train's camera frames; score results.

Thin: parses, calls ``estimator``, formats. See docs/estimator.md.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path
from typing import Annotated

import typer

from calib.cli_support import (
    InputError,
    emit_json,
    reporting,
    require_choice,
    run_app,
    say,
)
from estimator.annotate import AnnotationWriter, annotate_frame
from estimator.evaluate import read_jsonl, score_scene
from estimator.pipeline import EDGE_METHODS, RANGE_MODELS, Estimator
from estimator.segment import SEGMENTERS, make_segmenter
from estimator.sources import iter_frames
from estimator.train_setup import settings_from_train_config

app = typer.Typer(no_args_is_help=True, add_completion=False, pretty_exceptions_enable=False,
                  help="Range another train's carriages from their window bands; score results against truth.")

JsonOpt = Annotated[bool, typer.Option("--json", help="print exactly one JSON object on stdout")]


@app.callback()
def _group() -> None:
    """Range another train's carriages from their window bands; score results against truth."""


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


@app.command()
def run(
    inputs: Annotated[list[str], typer.Argument(help="images, directories, globs, videos, a camera index or a stream URL")],
    train_config: Annotated[Path, typer.Option("--train-config", help="the train's YAML (calibrated)")],
    out: Annotated[Path, typer.Option("--out", help="results, one JSON object per frame (JSON lines)")],
    annotate: Annotated[str | None, typer.Option("--annotate", help="write annotated frames to this directory, or to this .mp4")] = None,
    segmenter: Annotated[str, typer.Option("--segmenter", help=f"{' | '.join(SEGMENTERS)} (auto: the best available)")] = "auto",
    range_model: Annotated[str, typer.Option("--range-model", help="exact (level-frame geometry) | approx (the seed's D = H f / h)")] = "exact",
    edges: Annotated[str, typer.Option("--edges", help="subpixel | seed (the seed paper's mask-contour edges)")] = "subpixel",
    max_frames: Annotated[int | None, typer.Option("--max-frames", help="stop after this many frames")] = None,
    fleet: Annotated[Path | None, typer.Option("--fleet", help="fleet directory [default: the train file's]")] = None,
    json_: JsonOpt = False,
):
    """Range every visible carriage in each frame; write results.jsonl (docs/estimator.md)."""
    with reporting(json_):
        require_choice("--range-model", range_model, RANGE_MODELS)
        require_choice("--edges", edges, EDGE_METHODS)
        require_choice("--segmenter", segmenter, ("auto",) + SEGMENTERS)
        settings, train = settings_from_train_config(train_config, fleet, range_model=range_model, edge_method=edges)
        est = Estimator(settings, make_segmenter("classical" if segmenter == "auto" else segmenter))
        frames = iter_frames(inputs, max_frames)
        summary = _run(est, frames, out, annotate)
    summary.update({"ok": True, "train_id": train.train_id, "out": str(out), "segmenter": est.segmenter.name,
                    "range_model": range_model, "edges": edges, "annotate": annotate})
    if json_:
        emit_json(summary)
    else:
        say(f"{summary['frames']} frames ({summary['skipped_frames']} skipped), {summary['detections']} detections "
            f"-> {out}; {summary['timings']['frames_per_s']:.1f} frames/s")


def _run(est: Estimator, frames, out: Path, annotate: str | None) -> dict:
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


@app.command("eval")
def eval_(
    results: Annotated[Path, typer.Argument(help="results.jsonl of `estimate run`")],
    truth: Annotated[Path, typer.Option("--truth", help="truth.jsonl of `synth scene` (or a side line per frame)")],
    json_: JsonOpt = False,
):
    """Score results against truth: range RMSE, bias, coverage, recall, MIoU / MPA."""
    with reporting(json_):
        res = read_jsonl(results)
        for i, r in enumerate(res, 1):
            if "source" not in r or "detections" not in r:
                raise InputError(f"{results}:{i}: not a frame of `estimate run` (needs 'source' and 'detections')")
        summary = score_scene(truth, res)
    if json_:
        emit_json({"ok": True, **summary})
        return
    for k, v in summary.items():
        say(f"{k:32s} {v:.4f}" if isinstance(v, float) else f"{k:32s} {v}")


def main() -> None:
    sys.exit(run_app(app, "estimate"))
