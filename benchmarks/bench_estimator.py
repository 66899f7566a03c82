"""Estimator benchmark: the seed paper's Table 3 beside ours, and frames per second.

Renders the four preset scenes (40 frames each, JPEG) at the default rig's 8 deg
pitch (15-45 m) and at 5 deg (45-100 m), ranges them with the true intrinsics
twice in the same run: the seed's method as written (mask-contour edges, approx
model) and ours (sub-pixel edges, exact model), and scores both.

    .venv/bin/python benchmarks/bench_estimator.py [--frames 40] [--data DIR]

``--data`` keeps the rendered scenes (rendering is the slow part) for reuse.
Speed: JPEG decode included, annotation off, median of three passes.
"""

from __future__ import annotations

import argparse
import glob
import resource
import sys
import time
from pathlib import Path

import cv2
import numpy as np

from estimator.bandgeometry import Calibration
from estimator.evaluate import score_scene
from estimator.pipeline import Estimator, EstimatorSettings
from estimator.segment import ClassicalSegmenter
from estimator.stock import StockCandidate
from sim.dataset import write_scene
from sim.rig import default_rig
from sim.scene import TrainGeometry

SCENES = ("parallel", "glare", "windows-only", "single-car")
PAPER_RMSE_M = {"parallel": 0.7020, "glare": 1.0203, "windows-only": 1.2598, "single-car": 0.5239}
GEOMETRY = TrainGeometry(window_height_m=0.793)  # the seed paper's stock; typical windows otherwise
METHODS = {"seed": ("seed", "approx"), "ours": ("subpixel", "exact")}


def _render(root: Path, frames: int) -> None:
    for pitch in (8.0, 5.0):
        for s in SCENES:
            out = root / f"pitch{pitch:g}" / s
            if (out / "truth.jsonl").exists():
                continue
            sys.stderr.write(f"rendering {s} at {pitch:g} deg ...\n")
            write_scene(out, default_rig(pitch), GEOMETRY, s, frames,
                        np.random.default_rng(7), fmt="jpg")


def _run(est: Estimator, files: list[str]):
    results, times = [], []
    for f in files:
        t0 = time.perf_counter()
        img = cv2.imread(f)
        dets, _ = est.process(img)
        times.append(time.perf_counter() - t0)
        results.append({"source": f, "detections": dets})
    return results, times


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--frames", type=int, default=40)
    ap.add_argument("--data", type=Path, default=Path("out/bench-estimator"))
    args = ap.parse_args()
    cv2.setNumThreads(2)
    _render(args.data, args.frames)
    stock = (StockCandidate.of("mtr-m-train-twl", GEOMETRY),)
    rows = []
    speed = {m: [] for m in METHODS}
    for pitch in (8.0, 5.0):
        rig = default_rig(pitch)
        cal = Calibration(rig.camera, rig.pitch_rad, rig.roll_rad)
        for s in SCENES:
            d = args.data / f"pitch{pitch:g}" / s
            files = sorted(glob.glob(str(d / "frame_*.jpg")))
            row = {"scene": s, "pitch_deg": pitch}
            for name, (edges, model) in METHODS.items():
                est = Estimator(EstimatorSettings(cal, stock, edge_method=edges, range_model=model), ClassicalSegmenter())
                passes = [_run(est, files) for _ in range(3)]
                res = passes[0][0]
                fps = [len(files) / sum(t) for _, t in passes]
                speed[name].append(float(np.median(fps)))
                row[name] = score_scene(d / "truth.jsonl", res)
                row[name]["fps"] = float(np.median(fps))
            rows.append(row)
    print("| scene | pitch | paper RMSE (real data) | seed method RMSE / bias | ours RMSE / bias | ours median / p95 abs | coverage | recall | FP | within 2 sigma | MIoU / MPA | fps seed / ours |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        a, b = r["seed"], r["ours"]
        print(f"| {r['scene']} | {r['pitch_deg']:g} | {PAPER_RMSE_M[r['scene']]:.3f} | {a.get('rmse_m', float('nan')):.3f} / {a.get('bias_m', float('nan')):+.3f} "
              f"| {b.get('rmse_m', float('nan')):.3f} / {b.get('bias_m', float('nan')):+.3f} | {b.get('median_abs_error_m', float('nan')):.3f} / {b.get('p95_abs_error_m', float('nan')):.3f} "
              f"| {b['coverage']:.3f} | {b['recall']:.3f} | {b['false_positives']} | {b.get('within_2_sigma', float('nan')):.3f} "
              f"| {b['miou']:.3f} / {b['mpa']:.3f} | {a['fps']:.1f} / {b['fps']:.1f} |")
    mean = lambda m: float(np.mean([r[m]["rmse_m"] for r in rows if "rmse_m" in r[m]]))
    print(f"\nmean RMSE: paper {np.mean(list(PAPER_RMSE_M.values())):.3f} m (real data), seed method here {mean('seed'):.3f} m, ours {mean('ours'):.3f} m")
    print(f"frames/s (JPEG decode included, median over scenes): seed {np.median(speed['seed']):.1f}, ours {np.median(speed['ours']):.1f}")
    print(f"peak memory: {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f} MB")


if __name__ == "__main__":
    main()
