"""Rendering speed: frames per second at 1280x720, in one process, medians of several runs.

- turnout frames of each preset at 2x2 supersampling (the target: >= 2 frames/s
  on 2 cores, so a 2,000-frame training set takes minutes), and at 1x1 beside it;
- the whole `synth scene` pipeline (render, JPEG, mask, truth) per frame;
- one calibration capture (3x3 supersampling).

    .venv/bin/python benchmarks/bench_render.py [--frames N] [--json] [--no-readme]

Target (issue 3): at least 2 frames/s at 2x2 supersampling on 2 cores, each
preset (median over its frames). The results and the target table go into this
benchmark's block of benchmarks/README.md (``--no-readme``: not); exit code 3
when a target is missed.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from calib.config.files import load_target
from sim.calibration import BoardTexture, render_board_view, session_views
from sim.dataset import write_scene
from sim.presets import preset_sequence
from sim.rig import default_rig
from sim.scene import TrainGeometry
from sim.turnout import render_scene

sys.path.insert(0, str(Path(__file__).parent))
from targets import Target, add_readme_flag, finish  # noqa: E402

SS2_TARGET_FPS = 2.0  # issue 3: at least 2 frames/s at 1280x720, 2x2 supersampling, on 2 cores


def median_seconds(fn, items) -> float:
    times = []
    for it in items:
        t0 = time.perf_counter()
        fn(it)
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--frames", type=int, default=8, help="frames per preset (default 8)")
    ap.add_argument("--json", action="store_true", help="one JSON object on stdout (the tables on stderr)")
    add_readme_flag(ap)
    args = ap.parse_args()
    n = args.frames
    rig = default_rig()
    geom = TrainGeometry(window_height_m=0.793)
    rng = np.random.default_rng(0)
    render_scene(rig, preset_sequence("parallel", rig, geom, 1, rng)[0][0], rng, ss=1)  # warm the ray caches
    render_scene(rig, preset_sequence("parallel", rig, geom, 1, rng)[0][0], rng, ss=2)
    out = {"image_size": [1280, 720], "frames_per_preset": n, "statistic": "median", "presets": {}}
    for preset in ("parallel", "glare", "windows-only", "single-car", "random"):
        seq = preset_sequence(preset, rig, geom, n, np.random.default_rng(1))
        row = {}
        for ss in (1, 2):
            t = median_seconds(lambda it: render_scene(rig, it[0], rng, ss=ss, sensor=it[1]), seq)
            row[f"ss{ss}_fps"] = 1.0 / t
        out["presets"][preset] = row
    with tempfile.TemporaryDirectory() as d:
        t0 = time.perf_counter()
        write_scene(d, rig, geom, "random", n, np.random.default_rng(2), fmt="jpg", ss=2)
        out["pipeline_jpg_ss2_fps"] = n / (time.perf_counter() - t0)
    t = load_target("fleet_configs/targets/checkerboard-9x6.yaml").model
    tex = BoardTexture(t)
    views = session_views(rig, tex.geometry, "intrinsics", 4, np.random.default_rng(3))
    out["calibration_capture_ss3_s"] = median_seconds(lambda v: render_board_view(rig, v, tex, rng), views)
    text = (f"1280x720, {n} frames per preset, median seconds a frame, one process:\n\n"
            "| preset | 1x1 frames/s | 2x2 frames/s |\n|---|---|---|\n"
            + "\n".join(f"| {k} | {r['ss1_fps']:.2f} | {r['ss2_fps']:.2f} |" for k, r in out["presets"].items())
            + f"\n\n`synth scene` pipeline (render + JPEG + mask + truth) at 2x2: {out['pipeline_jpg_ss2_fps']:.2f} frames/s "
            f"({n} random frames, total time); a calibration capture at 3x3: {out['calibration_capture_ss3_s']:.2f} s (median of 4).")
    targets = [Target(f"{k}: frames/s at 2x2 (median of {n})", r["ss2_fps"], ">=", SS2_TARGET_FPS, "frames/s", "issue 3", ".2f")
               for k, r in out["presets"].items()]
    stream = sys.stderr if args.json else sys.stdout
    print(text, file=stream)
    code = finish("bench_render", text, targets, readme=not args.no_readme, out=stream)
    if args.json:
        print(json.dumps({**out, "targets": [t.as_dict() for t in targets], "exit_code": code}))
    return code


if __name__ == "__main__":
    sys.exit(main())
