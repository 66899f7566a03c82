"""Speed of `estimate run` on the busiest scenes, learned and classical segmenters in turn, several rounds.

    .venv/bin/python benchmarks/bench_speed.py [--rounds 3] [--data DIR]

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
"""

from __future__ import annotations

import argparse
import glob
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from bench_estimator import STOCK, _calibrated, _render, _throughput  # noqa: E402

from estimator.bandgeometry import Calibration  # noqa: E402
from estimator.learned import SHIPPED_MODEL_DIR, ModelSegmenter  # noqa: E402
from estimator.pipeline import Estimator, EstimatorSettings  # noqa: E402
from estimator.segment import ClassicalSegmenter  # noqa: E402
from sim.rig import default_rig  # noqa: E402

SCENES = (("parallel", 5.0), ("parallel", 8.0))  # four or five cars a frame: the most ranging work


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--data", type=Path, default=Path("out/bench-estimator"))
    args = ap.parse_args()
    _render(args.data, 40)
    print("| scene | pitch | calibration | segmenter | fps, median of rounds | fps, each round |")
    print("|---|---|---|---|---|---|")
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
                print(f"| {scene} | {pitch:g} | {cal_name} | {name} | {np.median(r):.1f} | {', '.join(f'{x:.1f}' for x in r)} |",
                      flush=True)


if __name__ == "__main__":
    main()
