"""Rendering speed: frames per second at 1280x720, in one process, medians of several runs.

- turnout frames of each preset at 2x2 supersampling (the target: >= 2 frames/s
  on 2 cores, so a 2,000-frame training set takes minutes), and at 1x1 beside it;
- the whole `synth scene` pipeline (render, JPEG, mask, truth) per frame;
- one calibration capture (3x3 supersampling).

    .venv/bin/python benchmarks/bench_render.py [--frames N] [--json]
"""

from __future__ import annotations

import json
import sys
import tempfile
import time

import numpy as np

from calib.config.files import load_target
from sim.calibration import BoardTexture, render_board_view, session_views
from sim.dataset import write_scene
from sim.presets import preset_sequence
from sim.rig import default_rig
from sim.scene import TrainGeometry
from sim.turnout import render_scene


def median_seconds(fn, items) -> float:
    times = []
    for it in items:
        t0 = time.perf_counter()
        fn(it)
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


def main() -> None:
    n = int(sys.argv[sys.argv.index("--frames") + 1]) if "--frames" in sys.argv else 8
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
    if "--json" in sys.argv:
        print(json.dumps(out))
        return
    print(f"{'preset':14s} {'ss=1 fps':>9s} {'ss=2 fps':>9s}")
    for k, r in out["presets"].items():
        print(f"{k:14s} {r['ss1_fps']:9.2f} {r['ss2_fps']:9.2f}")
    print(f"synth scene pipeline (render + JPEG + mask + truth), ss=2: {out['pipeline_jpg_ss2_fps']:.2f} frames/s")
    print(f"calibration capture, ss=3: {out['calibration_capture_ss3_s']:.2f} s each")


if __name__ == "__main__":
    main()
