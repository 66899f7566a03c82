"""Pictures and tables of a calibration: coverage, residual vectors, per-view errors."""

from __future__ import annotations

import csv
from pathlib import Path

import cv2
import numpy as np

from calib.intrinsics import CalibrationResult

__all__ = ["write_intrinsics_report"]


def write_intrinsics_report(result: CalibrationResult, views, out_dir: Path, gain: float = 200.0) -> list[Path]:
    """``coverage.png`` (corners per cell), ``residuals.png`` (vectors x ``gain``), ``views.csv``."""
    out_dir.mkdir(parents=True, exist_ok=True)
    sol = result.solution
    w, h = sol.camera.image_size_px
    cov = np.array(result.coverage["corners_per_cell"], float)
    heat = (255 * np.clip(cov / max(cov.max(), 1), 0, 1)).astype(np.uint8)
    heat = cv2.applyColorMap(cv2.resize(heat, (w, h), interpolation=cv2.INTER_NEAREST), cv2.COLORMAP_VIRIDIS)
    used = {v.name: v for v in views if v.name in result.views_used}
    for v in used.values():
        for q in v.q_px:
            cv2.circle(heat, (int(q[0]), int(q[1])), 2, (255, 255, 255), -1)
    cv2.putText(heat, f"corners per cell; {result.coverage['covered_fraction']:.0%} of cells covered", (20, 40),
                cv2.FONT_HERSHEY_SIMPLEX, 1.0, (255, 255, 255), 2, cv2.LINE_AA)
    res = np.zeros((h, w, 3), np.uint8)
    for name, r in zip(result.views_used, sol.residuals):
        v = used.get(name)
        if v is None:
            continue
        for q, e in zip(v.q_px, r):
            p0 = (int(q[0]), int(q[1]))
            p1 = (int(q[0] + gain * e[0]), int(q[1] + gain * e[1]))
            cv2.line(res, p0, p1, (0, 200, 255), 1, cv2.LINE_AA)
    cv2.putText(res, f"residuals x {gain:g}; RMS {sol.rms_px:.3f} px", (20, 40), cv2.FONT_HERSHEY_SIMPLEX, 1.0,
                (255, 255, 255), 2, cv2.LINE_AA)
    paths = [out_dir / "coverage.png", out_dir / "residuals.png", out_dir / "views.csv"]
    cv2.imwrite(str(paths[0]), heat)
    cv2.imwrite(str(paths[1]), res)
    with open(paths[2], "w", newline="") as f:
        wr = csv.writer(f)
        wr.writerow(["view", "used", "rms_px", "reason"])
        for name, rms in zip(result.views_used, sol.view_rms_px):
            wr.writerow([name, "yes", f"{rms:.4f}", ""])
        for r in result.views_rejected:
            wr.writerow([r["view"], "no", "", r["reason"]])
    return paths
