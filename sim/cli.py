"""`synth`: render calibration sessions and turnout scenes with exact ground truth.

Thin: parses, calls ``sim``, formats. See docs/synthetic-data.md.
"""

from __future__ import annotations

import re
import sys
import time
from pathlib import Path
from typing import Annotated, Optional

import numpy as np
import typer

from calib.cli_support import (
    InputError,
    JsonOpt,
    emit_json,
    reporting,
    require_choice,
    require_range,
    run_app,
    say,
)
from calib.config.files import load_line, load_target
from calib.config.fleet import FleetDir, open_train_config, resolve_fleet_dir
from sim.calibration import SESSION_KINDS, write_session
from sim.dataset import FORMATS, write_scene, write_sequence
from sim.presets import PRESETS, SETTINGS
from sim.sequences import SEQUENCES, line_sequence
from sim.rig import default_rig, rig_from_train
from sim.scene import TrainGeometry, train_geometry_from_stock

app = typer.Typer(no_args_is_help=True, add_completion=False, pretty_exceptions_enable=False,
                  help="Render calibration sessions and turnout scenes with exact ground truth.")

TrainOpt = Annotated[Optional[Path], typer.Option("--train-config", help="render with this train's camera and pitch")]
PitchOpt = Annotated[float, typer.Option("--pitch-deg", help="pitch of the default rig (without --train-config)")]
SeedOpt = Annotated[int, typer.Option("--seed", help="random seed: the same seed renders the same data")]
FleetOpt = Annotated[Optional[Path], typer.Option("--fleet", help="fleet directory (for --stock)")]
OutOpt = Annotated[Path, typer.Option("--out", help="output directory")]
FramesOpt = Annotated[int, typer.Option("--frames", help="number of frames")]
SupersamplingOpt = Annotated[int, typer.Option(help="samples per pixel along each axis")]


def _progress(label: str):
    start = time.perf_counter()

    def report(done: int, total: int) -> None:
        rate = done / max(time.perf_counter() - start, 1e-9)
        sys.stderr.write(f"\r{label}: {done}/{total} ({rate:.1f}/s)")
        if done == total:
            sys.stderr.write("\n")
        sys.stderr.flush()

    return report


def _rig(train_config: Path | None, pitch_deg: float, fleet: Path | None):
    if train_config is None:
        require_range("--pitch-deg", pitch_deg, -44.9, 44.9)
        return default_rig(pitch_deg), None
    loaded, fd = open_train_config(train_config, fleet)
    if loaded.model.camera is None:
        raise InputError(f"{train_config}: camera: the train has no calibration to render with")
    return rig_from_train(loaded.model), (loaded, fd)


@app.callback()
def _group() -> None:
    """Render calibration sessions and turnout scenes with exact ground truth."""


@app.command()
def calib(
    target: Annotated[Path, typer.Option("--target", help="target YAML")],
    kind: Annotated[str, typer.Option("--kind", help=f"{' | '.join(SESSION_KINDS)}")],
    views: Annotated[int, typer.Option("--views", help="number of captures")],
    out: OutOpt,
    bad_views: Annotated[int, typer.Option(help="captures with a real session's faults (intrinsics only)")] = 0,
    seed: SeedOpt = 0,
    train_config: TrainOpt = None,
    pitch_deg: PitchOpt = 8.0,
    fleet: FleetOpt = None,
    json_: JsonOpt = False,
):
    """A calibration session: PNG captures and truth.jsonl (camera, board poses, corners)."""
    with reporting(json_):
        require_choice("--kind", kind, SESSION_KINDS)
        require_range("--views", views, 1, 10000)
        require_range("--bad-views", bad_views, 0, views)
        t = load_target(target).model
        rig, _ = _rig(train_config, pitch_deg, fleet)
        records = write_session(out, rig, t, kind, views, np.random.default_rng(seed), bad_views=bad_views,
                                progress=_progress(f"rendering {kind} session"))
    summary = {"ok": True, "out": str(out), "kind": kind, "views": len(records), "target_type": t.target_type,
               "corrupt_views": [r["file"] for r in records if r["defects"]], "camera": rig.as_dict()}
    if json_:
        emit_json(summary)
    else:
        say(f"wrote {len(records)} {kind} views of {target.name} to {out}/ (truth in truth.jsonl)")


@app.command()
def scene(
    preset: Annotated[str, typer.Option("--preset", help=f"{' | '.join(PRESETS)}")],
    out: OutOpt,
    frames: FramesOpt = 40,
    fmt: Annotated[str, typer.Option("--format", help=f"{' | '.join(FORMATS)}")] = "png",
    setting: Annotated[Optional[str], typer.Option("--setting", help=f"the random preset's place, every frame: {' | '.join(SETTINGS)} [default: drawn per frame]")] = None,
    stock: Annotated[Optional[str], typer.Option("--stock", help="target stock id from the fleet catalogue [default: the train's first target stock, else the seed paper's stock]")] = None,
    supersampling: SupersamplingOpt = 2,
    seed: SeedOpt = 0,
    train_config: TrainOpt = None,
    pitch_deg: PitchOpt = 8.0,
    fleet: FleetOpt = None,
    json_: JsonOpt = False,
):
    """A turnout sequence: frames, instance masks and truth.jsonl (or a YOLO dataset)."""
    with reporting(json_):
        require_choice("--preset", preset, PRESETS)
        require_choice("--format", fmt, FORMATS)
        if setting is not None:
            require_choice("--setting", setting, SETTINGS)
            if preset != "random":
                raise InputError("--setting: only with --preset random (the other presets are fixed places)")
        require_range("--frames", frames, 1, 100000)
        require_range("--supersampling", supersampling, 1, 4)
        rig, opened = _rig(train_config, pitch_deg, fleet)
        if stock is None and opened is not None:
            stock = opened[0].model.target_stocks[0]
        if stock is not None:
            fd = opened[1] if opened is not None else FleetDir(resolve_fleet_dir(fleet)[0])
            geometry = train_geometry_from_stock(fd.load_stock(stock).model)
        else:
            geometry = TrainGeometry(window_height_m=0.793)  # the seed paper's Tsuen Wan Line stock
        summary = write_scene(out, rig, geometry, preset, frames, np.random.default_rng(seed), fmt=fmt,
                              ss=supersampling, progress=_progress(f"rendering {preset}"), setting=setting)
    summary.update({"ok": True, "preset": preset, "setting": setting, "camera": rig.as_dict(), "window_height_m": geometry.window_height_m})
    if json_:
        emit_json(summary)
    else:
        say(f"wrote {frames} {preset} frames ({summary['instances']} band instances) to {out}/")


@app.command()
def sequence(
    line: Annotated[Path, typer.Option("--line", help="the line's geometry (lines/<line_id>.yaml)")],
    at: Annotated[str, typer.Option("--at", help="where the camera train stands: TRACK:CHAINAGE_M, facing increasing chainage")],
    name: Annotated[str, typer.Option("--sequence", help=f"{' | '.join(SEQUENCES)}")],
    out: OutOpt,
    frames: FramesOpt = 100,
    fps: Annotated[float, typer.Option("--fps", help="frames per second")] = 25.0,
    target: Annotated[Optional[str], typer.Option("--target", help="the target train's track [default: the nearest beside the camera's]")] = None,
    supersampling: SupersamplingOpt = 2,
    seed: SeedOpt = 0,
    train_config: TrainOpt = None,
    pitch_deg: PitchOpt = 8.0,
    fleet: FleetOpt = None,
    json_: JsonOpt = False,
):
    """A moving sequence on a line's tracks: frames, masks and truth.jsonl with each zone's truth (sim/sequences.py)."""
    with reporting(json_):
        require_choice("--sequence", name, SEQUENCES)
        require_range("--frames", frames, 3, 100000)
        require_range("--fps", fps, 0.1, 1000.0)
        require_range("--supersampling", supersampling, 1, 4)
        m = AT_RE.match(at)
        if m is None:
            raise InputError(f"--at: expected TRACK:CHAINAGE_M, got {at!r}")
        loaded = load_line(line).model
        rig, _ = _rig(train_config, pitch_deg, fleet)
        geometry = TrainGeometry(window_height_m=0.793)
        try:
            seq = line_sequence(loaded, m["track"], float(m["chainage"]), rig, geometry, name, frames, fps,
                                np.random.default_rng(seed), target)
        except ValueError as exc:
            raise InputError(f"{line}: {exc}") from None
        summary = write_sequence(out, rig, seq, loaded.line_id, np.random.default_rng(seed + 1), ss=supersampling,
                                 progress=_progress(f"rendering {name}"))
    summary.update({"ok": True, "sequence": name, "fps": fps, "camera": rig.as_dict()})
    if json_:
        emit_json(summary)
    else:
        say(f"wrote {frames} frames of {name} on {loaded.line_id} (camera at {seq.at}, target on {seq.target_track}) "
            f"to {out}/")


AT_RE = re.compile(r"^(?P<track>[^:]+):(?P<chainage>[-+]?[0-9]*\.?[0-9]+)$")


def main() -> None:
    sys.exit(run_app(app, "synth"))
