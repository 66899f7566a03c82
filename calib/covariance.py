"""The calibration's full covariance: intrinsics from the corners' scatter, then pitch and roll with them.

Intrinsics (what mrcal reports, and what OpenCV's ``calibrateCameraExtended`` reduces to
standard deviations): the least-squares solution's covariance ``s^2 (J^T J)^-1`` over
the free intrinsics and every view's pose, the poses eliminated by their Schur
complement, ``s^2`` the residuals' variance. Only the parameters a distortion model
leaves free are in it (a term held at zero has no uncertainty).

Pitch and roll are measured with those intrinsics, so they inherit their errors: the
pitch absorbs most of an error of cy (the horizon row is what the plumb views fix).
``joint_with_mounting`` stacks the two: with ``G = d(pitch, roll) / d(intrinsics)``
(the measurement repeated with each intrinsic moved),

    cov = [[C, C G^T], [G C, G C G^T + M]]

where ``C`` is the intrinsics' covariance and ``M`` the pitch and roll's own (from the
plumb views' scatter with the intrinsics held). Pure numerics, no I/O; radians inside.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

__all__ = ["INTRINSIC_NAMES", "FREE_PARAMETERS", "ParameterCovariance", "intrinsics_covariance",
           "joint_with_mounting", "intrinsic_vector", "with_intrinsics"]

#: every intrinsic parameter in OpenCV's order (fx fy cx cy, then the distortion coefficients)
INTRINSIC_NAMES = ("fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2", "k3", "k4", "k5", "k6")

#: the parameters each distortion model of ``calib.intrinsics.MODELS`` leaves free
FREE_PARAMETERS = {
    "k1k2": ("fx", "fy", "cx", "cy", "k1", "k2"),
    "k1k2p1p2": ("fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2"),
    "k1k2k3": ("fx", "fy", "cx", "cy", "k1", "k2", "k3"),
    "k1k2p1p2k3": ("fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2", "k3"),
    "rational": INTRINSIC_NAMES,
}


@dataclass(frozen=True)
class ParameterCovariance:
    """A covariance over named parameters (``names`` (P,), ``matrix`` (P, P); pitch, roll in radians)."""

    names: tuple[str, ...]
    matrix: np.ndarray

    @property
    def std(self) -> np.ndarray:
        return np.sqrt(np.clip(np.diag(self.matrix), 0.0, None))

    @property
    def correlation(self) -> np.ndarray:
        s = self.std
        with np.errstate(divide="ignore", invalid="ignore"):
            c = self.matrix / np.outer(s, s)
        c = np.where(np.outer(s, s) > 0, c, 0.0)
        np.fill_diagonal(c, 1.0)
        return np.clip(c, -1.0, 1.0)

    def sigma(self, name: str) -> float:
        return float(self.std[self.names.index(name)]) if name in self.names else 0.0

    @classmethod
    def from_std_correlation(cls, names, std, correlation) -> "ParameterCovariance":
        s = np.asarray(std, np.float64)
        return cls(tuple(names), np.asarray(correlation, np.float64) * np.outer(s, s))


def intrinsic_vector(camera, names) -> np.ndarray:
    """The values of ``names`` (of ``INTRINSIC_NAMES``) in a ``calib.camera.CameraModel``."""
    dist = list(camera.dist) + [0.0] * (8 - len(camera.dist))
    allv = dict(zip(INTRINSIC_NAMES, [camera.fx, camera.fy, camera.cx, camera.cy, *dist[:8]]))
    return np.array([allv[n] for n in names], np.float64)


def with_intrinsics(camera, names, values):
    """A copy of ``camera`` with the parameters ``names`` set to ``values`` (distortion padded as needed)."""
    from calib.camera import CameraModel

    allv = dict(zip(INTRINSIC_NAMES, intrinsic_vector(camera, INTRINSIC_NAMES)))
    allv.update(zip(names, (float(v) for v in values)))
    n = max([len(camera.dist)] + [INTRINSIC_NAMES.index(k) - 3 for k in names if k in INTRINSIC_NAMES[4:]])
    dist = tuple(allv[k] for k in INTRINSIC_NAMES[4:4 + n])
    return CameraModel(tuple(camera.image_size_px), allv["fx"], allv["fy"], allv["cx"], allv["cy"], dist)


def intrinsics_covariance(views, rvecs, tvecs, camera, model: str) -> ParameterCovariance:
    """Covariance of the free intrinsics of ``model`` from a solution's views and poses.

    ``views``: ``calib.intrinsics.View`` (board points, pixels); ``rvecs``, ``tvecs`` their
    solved poses; ``camera`` the solved ``CameraModel``.
    """
    names = FREE_PARAMETERS[model]
    cols = [6 + INTRINSIC_NAMES.index(n) for n in names]
    n_dist = 8 if model == "rational" else 5
    dist = np.zeros(n_dist)
    dist[:len(camera.dist)] = camera.dist[:n_dist]
    p = len(names)
    A = np.zeros((p, p))
    sq, n_res = 0.0, 0
    for v, r, t in zip(views, rvecs, tvecs):
        q, J = cv2.projectPoints(np.asarray(v.p_board, np.float64), np.asarray(r, np.float64),
                                 np.asarray(t, np.float64), camera.K, dist)
        e = v.q_px - q.reshape(-1, 2)
        sq += float((e**2).sum())
        n_res += e.size
        Ji, Jp = J[:, cols], J[:, :6]
        C = Jp.T @ Jp
        B = Ji.T @ Jp
        A += Ji.T @ Ji - B @ np.linalg.solve(C, B.T)
    dof = max(n_res - p - 6 * len(views), 1)
    return ParameterCovariance(names, np.linalg.inv(A) * (sq / dof))


def joint_with_mounting(intr: ParameterCovariance, mounting_cov: np.ndarray, G: np.ndarray) -> ParameterCovariance:
    """Intrinsics and (pitch, roll) in one covariance (module docstring); ``G`` (2, P) in radians per unit."""
    C = intr.matrix
    top = np.hstack([C, C @ G.T])
    bottom = np.hstack([G @ C, G @ C @ G.T + np.asarray(mounting_cov)])
    return ParameterCovariance(intr.names + ("pitch", "roll"), np.vstack([top, bottom]))
