"""Camera pitch and roll from a board hung plumb or laid level, with the train's intrinsics.

Per view: ``solvePnP`` gives the board's rotation in the camera frame; a plumb
board's y axis, or a level board's normal, is gravity. With ``g_cam`` the
downward vertical in camera coordinates (docs/conventions.md)::

    g_cam = (cos(pitch) sin(roll), cos(pitch) cos(roll), sin(pitch))

so ``pitch = asin(g_z)`` and ``roll = atan2(g_x, g_y)``. The views' values are
combined robustly (median, outliers beyond 4 robust sigmas dropped), then solved
jointly. Given the intrinsics' covariance, the measurement is repeated with each
intrinsic moved by its sigma, and the result carries the joint covariance of the
intrinsics with pitch and roll (``calib.covariance.joint_with_mounting``): a pitch is
only as good as the cy it was measured with, and its error follows cy's.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from calib.camera import CameraModel
from calib.covariance import ParameterCovariance, intrinsic_vector, joint_with_mounting, with_intrinsics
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
    covariance: ParameterCovariance | None = None  # intrinsics with pitch and roll (radians), when given theirs


def gravity_from_pose(R_cam_board: np.ndarray, board: str) -> np.ndarray:
    """Downward vertical in camera coordinates from a board's rotation (sign fixed: down the image)."""
    g = R_cam_board[:, 1] if board == "plumb" else R_cam_board[:, 2]
    return g if g[1] > 0 else -g  # a board's 180-degree ambiguity (checkerboards) flips its axes


_FLIP = np.diag([-1.0, -1.0, 1.0])  # a board seen upside down: 180 degrees about its normal
_LEVEL_BASE = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])  # columns: x, y = towards camera, z = down


def _Ry(psi: float) -> np.ndarray:
    c, s = np.cos(psi), np.sin(psi)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def _pose_ippe(v: View, camera: CameraModel):
    """The better of IPPE's two planar solutions, polished by Levenberg-Marquardt."""
    n, rvecs, tvecs, errs = cv2.solvePnPGeneric(v.p_board, v.q_px, camera.K, camera.dist_array, flags=cv2.SOLVEPNP_IPPE)
    if not n:
        return None
    i = int(np.argmin(np.asarray(errs).ravel()))
    ok, r, t = cv2.solvePnP(v.p_board, v.q_px, camera.K, camera.dist_array, rvecs[i].copy(), tvecs[i].copy(),
                            useExtrinsicGuess=True, flags=cv2.SOLVEPNP_ITERATIVE)
    if not ok or not (np.all(np.isfinite(r)) and np.all(np.isfinite(t))):
        return None  # degenerate corners (a single row of them, say): IPPE gives NaN, not a failure
    return cv2.Rodrigues(r)[0], t.ravel()


def measure_pitch(views: list[View], camera: CameraModel, board: str,
                  intrinsics_cov: ParameterCovariance | None = None) -> PitchResult:
    """Pitch and roll solved jointly over all views, each board constrained plumb (or level).

    Every view's board may turn about the vertical (its yaw) and sit anywhere,
    but its y axis (plumb) or its normal (level) is gravity: 2 + 4 per view
    unknowns, not 6 per view, which matters with a telephoto lens, where one
    board's tilt is poorly seen. Views far from the others are dropped first.
    ``intrinsics_cov``: the intrinsics' covariance; the result's sigmas and
    ``covariance`` then hold what their errors do to pitch and roll.
    """
    from scipy.optimize import least_squares

    from calib.camera import project_points
    from calib.level import R_level_cam

    if board not in BOARDS:
        raise ValueError(f"board: must be one of {', '.join(BOARDS)}, got {board!r}")
    rows, inits, unsolved = [], [], []
    for v in views:
        pose = _pose_ippe(v, camera)
        if pose is None:
            unsolved.append({"view": v.name, "reason": "no board pose could be solved from its corners (degenerate)"})
            continue
        R, t = pose
        g = gravity_from_pose(R, board)
        rows.append((v, float(np.degrees(np.arcsin(np.clip(g[2], -1, 1)))), float(np.degrees(np.arctan2(g[0], g[1])))))
        inits.append((R, t))
    if not rows:
        raise ValueError("views: no board pose could be solved")
    pitch0 = np.array([r[1] for r in rows])
    roll0 = np.array([r[2] for r in rows])
    keep = np.ones(len(rows), bool)
    for x in (pitch0, roll0):
        med = np.median(x)
        mad = 1.4826 * np.median(np.abs(x - med)) + 1e-6
        keep &= np.abs(x - med) <= max(5 * mad, 0.5)
    used = [i for i in range(len(rows)) if keep[i]]
    p0, r0 = np.radians(np.median(pitch0[keep])), np.radians(np.median(roll0[keep]))
    R_lc0 = R_level_cam(p0, r0)
    bases, x0 = [], [p0, r0]
    for i in used:
        R, t = inits[i]
        if board == "plumb":
            base = _FLIP if R[1, 1] < 0 else np.eye(3)
        else:
            base = _LEVEL_BASE
        Rl = R_lc0 @ R @ base.T  # ~ Ry(psi)
        bases.append(base)
        x0 += [np.arctan2(Rl[0, 2], Rl[2, 2]), *t]

    def solve(cam: CameraModel, start):
        def residuals(x):
            R_lc = R_level_cam(x[0], x[1])
            out = []
            for k, i in enumerate(used):
                psi, t = x[2 + 4 * k], x[3 + 4 * k: 6 + 4 * k]
                R_cb = R_lc.T @ _Ry(psi) @ bases[k]
                v = rows[i][0]
                out.append((project_points(cam, v.p_board @ R_cb.T + t) - v.q_px).ravel())
            return np.concatenate(out)

        return least_squares(residuals, np.array(start), method="lm", x_scale="jac")

    sol = solve(camera, x0)
    J = sol.jac
    dof = max(len(sol.fun) - len(sol.x), 1)
    s2 = float(sol.fun @ sol.fun / dof)
    mount_cov = (np.linalg.pinv(J.T @ J) * s2)[:2, :2]  # pitch and roll with the intrinsics held
    joint = None
    if intrinsics_cov is not None:
        # d(pitch, roll) / d(each intrinsic): the measurement repeated with it moved by its sigma
        G = np.zeros((2, len(intrinsics_cov.names)))
        value = intrinsic_vector(camera, intrinsics_cov.names)
        for k, (name, sd) in enumerate(zip(intrinsics_cov.names, intrinsics_cov.std)):
            if sd > 0:
                moved = solve(with_intrinsics(camera, (name,), (value[k] + sd,)), sol.x)
                G[:, k] = (moved.x[:2] - sol.x[:2]) / sd
        joint = joint_with_mounting(intrinsics_cov, mount_cov, G)
        mount_cov = joint.matrix[-2:, -2:]
    pitch, roll = float(np.degrees(sol.x[0])), float(np.degrees(sol.x[1]))
    pitch_std = float(np.degrees(np.sqrt(mount_cov[0, 0])))
    roll_std = float(np.degrees(np.sqrt(mount_cov[1, 1])))
    horizon = camera.cy - camera.fy * np.tan(sol.x[0])
    return PitchResult(pitch, roll, pitch_std, roll_std, [rows[i][0].name for i in used],
                       unsolved + [{"view": rows[i][0].name,
                                    "reason": f"alone it gives pitch {pitch0[i]:.2f} / roll {roll0[i]:.2f} deg, "
                                              "far from the other views"} for i in range(len(rows)) if not keep[i]],
                       [{"view": r[0].name, "pitch_deg": r[1], "roll_deg": r[2]} for r in rows], float(horizon), joint)
