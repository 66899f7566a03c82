"""Camera-model speed and exactness against OpenCV, in one process.

Unprojects every pixel of a 1280x720 frame (921,600 points) with our Newton
undistortion and with cv2.undistortPoints (5 fixed-point iterations by
default, and iterated to convergence), and reports median wall times over
several runs plus the worst round-trip error in pixels of each.

    .venv/bin/python benchmarks/bench_camera.py [--json] [--no-readme]

Target (issue 2): ours round-trips project(unproject(q)) within 1e-6 px over the
whole image. The results and the target table go into this benchmark's block of
benchmarks/README.md (``--no-readme``: not); exit code 3 when the target is missed.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import cv2
import numpy as np

from calib.camera import CameraModel, project_points, unproject_points_z1

sys.path.insert(0, str(Path(__file__).parent))
from targets import Target, add_readme_flag, finish  # noqa: E402

RUNS = 5
ROUNDTRIP_TARGET_PX = 1e-6  # issue 2: round trip within 1e-6 px over the whole image
LABELS = {"ours_newton": "ours (Newton, analytic Jacobian)",
          "cv2_default_5_iterations": "`cv2.undistortPoints` default (5 fixed-point iterations)",
          "cv2_iterated": "`cv2.undistortPoints` iterated to 1e-12"}


def median_time(fn) -> tuple[float, object]:
    times, out = [], None
    for _ in range(RUNS):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return float(np.median(times)), out


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--json", action="store_true", help="one JSON object on stdout (the tables on stderr)")
    add_readme_flag(ap)
    args = ap.parse_args()
    cv2.setNumThreads(1)
    cam = CameraModel((1280, 720), 2950.0, 2950.0, 641.0, 358.0, (-0.12, 0.4, 2e-4, -3e-4, 0.0))
    u, v = np.meshgrid(np.arange(1280.0), np.arange(720.0))
    q = np.stack([u, v], -1).reshape(-1, 2)
    qcv = q.reshape(-1, 1, 2)
    crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 50, 1e-12)

    def err(xy):
        return float(np.abs(project_points(cam, np.c_[xy, np.ones(len(xy))]) - q).max())

    results = {}
    t, p = median_time(lambda: unproject_points_z1(cam, q))
    results["ours_newton"] = {"ms": 1e3 * t, "max_roundtrip_err_px": err(p[:, :2])}
    t, xy = median_time(lambda: cv2.undistortPoints(qcv, cam.K, cam.dist_array).reshape(-1, 2))
    results["cv2_default_5_iterations"] = {"ms": 1e3 * t, "max_roundtrip_err_px": err(xy)}
    t, xy = median_time(lambda: cv2.undistortPoints(qcv, cam.K, cam.dist_array, criteria=crit).reshape(-1, 2))
    results["cv2_iterated"] = {"ms": 1e3 * t, "max_roundtrip_err_px": err(xy)}
    targets = [Target("ours: worst round-trip error over the 1280x720 frame", results["ours_newton"]["max_roundtrip_err_px"],
                      "<=", ROUNDTRIP_TARGET_PX, "px", "issue 2", ".1e")]
    text = (f"{len(q):,} points (every pixel of a 1280x720 frame, default rig), median of {RUNS} runs, one process:\n\n"
            "| method | ms | worst round-trip error (px) |\n|---|---|---|\n"
            + "\n".join(f"| {LABELS[k]} | {r['ms']:.0f} | {r['max_roundtrip_err_px']:.1e} |" for k, r in results.items()))
    stream = sys.stderr if args.json else sys.stdout
    print(text, file=stream)
    code = finish("bench_camera", text, targets, readme=not args.no_readme, out=stream)
    if args.json:
        out = {"points": len(q), "runs": RUNS, "statistic": "median", "results": results,
               "targets": [t.as_dict() for t in targets], "exit_code": code}
        print(json.dumps(out))
    return code


if __name__ == "__main__":
    sys.exit(main())
