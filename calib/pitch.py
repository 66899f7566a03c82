"""Camera pitch and roll from a board hung plumb or laid level, with the train's intrinsics.

Per view: ``solvePnP`` gives the board's rotation in the camera frame; a plumb
board's y axis, or a level board's normal, is gravity. With ``g_cam`` the
downward vertical in camera coordinates (docs/conventions.md)::

    g_cam = (cos(pitch) sin(roll), cos(pitch) cos(roll), sin(pitch))

so ``pitch = asin(g_z)`` and ``roll = atan2(g_x, g_y)``. The views' values are
combined robustly (median, outliers beyond 4 robust sigmas dropped), and the
reported standard deviation adds the principal point's uncertainty: a pitch
is only as good as the cy it was measured with.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from calib.camera import CameraModel
from calib.intrinsics import View

__all__ = ["PitchResult", "measure_pitch", "gravity_from_pose", "BOARDS"]

BOARDS = ("plumb", "level")


@dataclass
class PitchResult:
    pitch_deg: float
    roll_deg: float
    pitch_std_deg: float
    roll_std_deg: float
    views_used: list
    views_rejected: list
    per_view: list  # [{"view", "pitch_deg", "roll_deg"}]
    horizon_row_px: float  # row of the horizon at the principal point's column


def gravity_from_pose(R_cam_board: np.ndarray, board: str) -> np.ndarray:
    """Downward vertical in camera coordinates from a board's rotation (sign fixed: down the image)."""
    g = R_cam_board[:, 1] if board == "plumb" else R_cam_board[:, 2]
    return g if g[1] > 0 else -g  # a board's 180-degree ambiguity (checkerboards) flips its axes


def measure_pitch(views: list[View], camera: CameraModel, board: str, cy_std_px: float = 0.0) -> PitchResult:
    if board not in BOARDS:
        raise ValueError(f"board: must be one of {', '.join(BOARDS)}, got {board!r}")
    rows = []
    for v in views:
        ok, rvec, _ = cv2.solvePnP(v.p_board, v.q_px, camera.K, camera.dist_array, flags=cv2.SOLVEPNP_ITERATIVE)
        if not ok:
            continue
        R, _ = cv2.Rodrigues(rvec)
        g = gravity_from_pose(R, board)
        rows.append((v.name, float(np.degrees(np.arcsin(np.clip(g[2], -1, 1)))), float(np.degrees(np.arctan2(g[0], g[1])))))
    if not rows:
        raise ValueError("views: no board pose could be solved")
    pitch = np.array([r[1] for r in rows])
    roll = np.array([r[2] for r in rows])
    keep = np.ones(len(rows), bool)
    for x in (pitch, roll):
        med = np.median(x)
        mad = 1.4826 * np.median(np.abs(x - med)) + 1e-6
        keep &= np.abs(x - med) <= max(4 * mad, 0.02)
    n = int(keep.sum())
    se_p = float(np.std(pitch[keep], ddof=1) / np.sqrt(n)) if n > 1 else float("nan")
    se_r = float(np.std(roll[keep], ddof=1) / np.sqrt(n)) if n > 1 else float("nan")
    # the principal point trades against the rotation: its uncertainty is the pitch's too
    pitch_std = float(np.hypot(se_p if np.isfinite(se_p) else 0.0, np.degrees(cy_std_px / camera.fy)))
    roll_std = float(se_r if np.isfinite(se_r) else 0.0)
    p = float(np.mean(pitch[keep]))
    r = float(np.mean(roll[keep]))
    horizon = camera.cy - camera.fy * np.tan(np.radians(p))
    return PitchResult(p, r, pitch_std, roll_std, [rows[i][0] for i in range(len(rows)) if keep[i]],
                       [{"view": rows[i][0], "reason": f"pitch {pitch[i]:.3f} / roll {roll[i]:.3f} deg far from the others"}
                        for i in range(len(rows)) if not keep[i]],
                       [{"view": a, "pitch_deg": b, "roll_deg": c} for a, b, c in rows], float(horizon))
