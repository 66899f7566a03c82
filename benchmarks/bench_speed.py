"""Speed of `estimate run` on the busiest scenes, learned and classical segmenters in turn, several rounds.

    .venv/bin/python benchmarks/bench_speed.py [--rounds 3] [--data DIR] [--no-readme]

This machine is shared and its speed drifts by 10-20 % within minutes (one
scene's frames per second moves more between two runs of the other
benchmarks than between two segmenters in one run). So the two segmenters
are timed in alternation, round after round, on the same frames: the
medians over rounds compare them, and their spread says how far to trust
one number. ``estimate run``'s loop as it runs by default on 2 cores:
2 worker processes, the network on one thread each, JPEG decode included,
annotation off, the workers' start left out (``frames_per_s_running``).
Two calibrations: the true one, and the one the tools commission (its
sigmas propagated through every sample: what a real train's config costs).

Target (issue 5): at least 30 frames/s, decode included, on 2 cores, for each
scene, calibration and segmenter: the median of its rounds. Exit code 3 when
one is missed; the results and the target table go into this benchmark's
block of benchmarks/README.md unless ``--no-readme``.
"""

from __future__ import annotations

import argparse
import glob
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from bench_estimator import FPS_MIN, STOCK, _calibrated, _render, _throughput  # noqa: E402
from targets import Target, add_readme_flag, finish  # noqa: E402

from estimator.bandgeometry import Calibration  # noqa: E402
from estimator.learned import SHIPPED_MODEL_DIR, ModelSegmenter  # noqa: E402
from estimator.pipeline import Estimator, EstimatorSettings  # noqa: E402
from estimator.segment import ClassicalSegmenter  # noqa: E402
from sim.rig import default_rig  # noqa: E402

SCENES = (("parallel", 5.0), ("parallel", 8.0))  # four or five cars a frame: the most ranging work


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--data", type=Path, default=Path("out/bench-estimator"))
    add_readme_flag(ap)
    args = ap.parse_args()
    _render(args.data, 40)
    lines = ["| scene | pitch | calibration | segmenter | fps, median of rounds | fps, each round |", "|---|---|---|---|---|---|"]
    print("\n".join(lines), flush=True)
    targets = []
    for scene, pitch in SCENES:
        rig = default_rig(pitch)
        files = sorted(glob.glob(str(args.data / f"pitch{pitch:g}" / scene / "frame_*.jpg")))
        cals = {"true": Calibration(rig.camera, rig.pitch_rad, rig.roll_rad), "commissioned": _calibrated(args.data, pitch)}
        for cal_name, cal in cals.items():
            settings = EstimatorSettings(cal, STOCK, camera_height_above_rail_m=rig.height_above_rail_m)
            segs = {"learned": ModelSegmenter(SHIPPED_MODEL_DIR, threads=1), "classical": ClassicalSegmenter()}
            rates = {name: [] for name in segs}
            for _ in range(args.rounds):
                for name, seg in segs.items():
                    rates[name].append(_throughput(Estimator(settings, seg), files))
            for name, r in rates.items():
                lines.append(f"| {scene} | {pitch:g} | {cal_name} | {name} | {np.median(r):.1f} | {', '.join(f'{x:.1f}' for x in r)} |")
                print(lines[-1], flush=True)
                targets.append(Target(f"{scene} {pitch:g} deg, {cal_name} calibration, {name}: frames/s, median of "
                                      f"{len(r)} rounds", float(np.median(r)) if r else None, ">=", FPS_MIN, "frames/s",
                                      "issue 5", ".1f"))
    return finish("bench_speed", "\n".join(lines), targets, readme=not args.no_readme,
                  note=f"`estimate run`'s loop with 2 workers, {args.rounds} rounds, scenes from {args.data}")


if __name__ == "__main__":
    sys.exit(main())
