"""Camera-model speed and exactness against OpenCV, in one process.

Unprojects every pixel of a 1280x720 frame (921,600 points) with our Newton
undistortion and with cv2.undistortPoints (5 fixed-point iterations by
default, and iterated to convergence), and reports median wall times over
several runs plus the worst round-trip error in pixels of each.

    .venv/bin/python benchmarks/bench_camera.py [--json]
"""

from __future__ import annotations

import json
import sys
import time

import cv2
import numpy as np

from calib.camera import CameraModel, project_points, unproject_points_z1

RUNS = 5


def median_time(fn) -> tuple[float, object]:
    times, out = [], None
    for _ in range(RUNS):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return float(np.median(times)), out


def main() -> None:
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
    out = {"points": len(q), "runs": RUNS, "statistic": "median", "results": results}
    if "--json" in sys.argv:
        print(json.dumps(out))
    else:
        for k, r in results.items():
            print(f"{k:28s} {r['ms']:8.1f} ms   max round-trip error {r['max_roundtrip_err_px']:.2e} px")


if __name__ == "__main__":
    main()
