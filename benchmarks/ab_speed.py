"""`estimate run`'s speed now against an earlier commit, in alternation (is a change slower?).

    .venv/bin/python benchmarks/ab_speed.py --base REV [--rounds 5] [--scene parallel --pitch 8]

The machine is shared and drifts by 10-20 % within minutes, so the two trees
are timed in turn, round after round, on the same frames (``bench_speed``'s
busiest scenes, rendered by ``bench_estimator``): this tree, then a
``git worktree`` of REV (its own code and its own shipped model), each in a
fresh process, the shipped model with 2 workers as ``estimate run`` runs by
default (``frames_per_s_running``). Prints each round and the medians; exits 3
when this tree's median is more than ``--tolerance`` (5 %) slower than the
base's. Nothing is written to benchmarks/README.md: the figure belongs to the
change, and goes into its closing note.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
MEASURE = r"""
import glob, json, sys
sys.path.insert(0, "benchmarks")
from bench_estimator import STOCK, _throughput
from estimator.bandgeometry import Calibration
from estimator.learned import SHIPPED_MODEL_DIR, ModelSegmenter
from estimator.pipeline import Estimator, EstimatorSettings
from sim.rig import default_rig
data, scene, pitch = sys.argv[1], sys.argv[2], float(sys.argv[3])
rig = default_rig(pitch)
cal = Calibration(rig.camera, rig.pitch_rad, rig.roll_rad)
files = sorted(glob.glob(f"{data}/pitch{pitch:g}/{scene}/frame_*.jpg"))
est = Estimator(EstimatorSettings(cal, STOCK, camera_height_above_rail_m=rig.height_above_rail_m),
                ModelSegmenter(SHIPPED_MODEL_DIR, threads=1))
print(json.dumps({"fps": _throughput(est, files)}))
"""


def _fps(tree: Path, data: Path, scene: str, pitch: float) -> float:
    env = dict(os.environ, PYTHONPATH=f"{tree}{os.pathsep}{tree / 'benchmarks'}")
    out = subprocess.run([sys.executable, "-c", MEASURE, str(data), scene, str(pitch)], cwd=tree, env=env,
                         check=True, capture_output=True, text=True)
    return float(json.loads(out.stdout.strip().splitlines()[-1])["fps"])


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--base", required=True, help="the earlier commit (a git revision)")
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--scene", default="parallel")
    ap.add_argument("--pitch", type=float, default=8.0)
    ap.add_argument("--data", type=Path, default=ROOT / "out" / "bench-estimator")
    ap.add_argument("--tolerance", type=float, default=0.05)
    args = ap.parse_args()
    if not (args.data / f"pitch{args.pitch:g}" / args.scene).is_dir():
        sys.stderr.write(f"{args.data}: no {args.scene} frames at {args.pitch:g} deg (run benchmarks/bench_estimator.py)\n")
        return 1
    with tempfile.TemporaryDirectory() as tmp:
        base = Path(tmp) / "base"
        subprocess.run(["git", "worktree", "add", "--detach", "-q", str(base), args.base], cwd=ROOT, check=True)
        try:
            now, then = [], []
            for k in range(args.rounds):
                now.append(_fps(ROOT, args.data.resolve(), args.scene, args.pitch))
                then.append(_fps(base, args.data.resolve(), args.scene, args.pitch))
                sys.stderr.write(f"round {k + 1}: this tree {now[-1]:.1f} frames/s, {args.base} {then[-1]:.1f}\n")
        finally:
            subprocess.run(["git", "worktree", "remove", "--force", str(base)], cwd=ROOT, check=False)
    a, b = float(np.median(now)), float(np.median(then))
    print(json.dumps({"scene": args.scene, "pitch_deg": args.pitch, "rounds": args.rounds, "base": args.base,
                      "frames_per_s": {"this": now, "base": then}, "median": {"this": a, "base": b},
                      "ratio": a / b}))
    return 0 if a >= (1 - args.tolerance) * b else 3


if __name__ == "__main__":
    sys.exit(main())
