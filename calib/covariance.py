"""The calibration's full covariance: named parameters, intrinsics with pitch and roll.

The intrinsics' own comes from the corners' fit (``calib.intrinsics.intrinsics_covariance``);
only the parameters a distortion model leaves free are in it (a term held at zero has no
uncertainty).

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
from functools import cached_property

import numpy as np

__all__ = ["INTRINSIC_NAMES", "FREE_PARAMETERS", "ParameterCovariance", "joint_with_mounting", "intrinsic_vector",
           "with_intrinsics", "projection_sigma_px"]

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

    @cached_property
    def std(self) -> np.ndarray:
        return np.sqrt(np.clip(np.diag(self.matrix), 0.0, None))

    @cached_property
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
    """A copy of ``camera`` with the parameters ``names`` set to ``values`` (distortion padded as needed;
    coefficients not named, thin-prism ones included, kept)."""
    from calib.camera import CameraModel

    k = dict(zip(("fx", "fy", "cx", "cy"), (camera.fx, camera.fy, camera.cx, camera.cy)))
    dist = list(camera.dist)
    for name, v in zip(names, values):
        if name in k:
            k[name] = float(v)
        else:
            i = INTRINSIC_NAMES.index(name) - 4
            dist += [0.0] * max(i + 1 - len(dist), 0)
            dist[i] = float(v)
    return CameraModel(tuple(camera.image_size_px), k["fx"], k["fy"], k["cx"], k["cy"], tuple(dist))


def joint_with_mounting(intr: ParameterCovariance, mounting_cov: np.ndarray, G: np.ndarray) -> ParameterCovariance:
    """Intrinsics and (pitch, roll) in one covariance (module docstring); ``G`` (2, P) in radians per unit."""
    C = intr.matrix
    top = np.hstack([C, C @ G.T])
    bottom = np.hstack([G @ C, G @ C @ G.T + np.asarray(mounting_cov)])
    return ParameterCovariance(intr.names + ("pitch", "roll"), np.vstack([top, bottom]))


def projection_sigma_px(camera, cov: ParameterCovariance, q_px: np.ndarray) -> np.ndarray:
    """One sigma (px, along the worst direction) of where the ray seen at each pixel ``q_px`` (N, 2) lands,
    the camera's intrinsics drawn from ``cov`` (its intrinsic parameters; pitch and roll ignored).

    The ray is held fixed in the camera frame, so a principal point's uncertainty shows in full
    (mrcal's default holds a point of the boards' frame instead, which a rotation can absorb).
    Finite differences of one sigma per parameter, then ``J C J^T`` per pixel.
    """
    from calib.camera import project_points, unproject_points_z1

    q = np.asarray(q_px, np.float64).reshape(-1, 2)
    keep = [k for k, n in enumerate(cov.names) if n in INTRINSIC_NAMES and cov.std[k] > 0]
    if not keep:
        return np.zeros(len(q))
    rays = unproject_points_z1(camera, q)
    base = project_points(camera, rays)
    value = intrinsic_vector(camera, [cov.names[k] for k in keep])
    J = np.stack([(project_points(with_intrinsics(camera, (cov.names[k],), (value[i] + cov.std[k],)), rays) - base)
                  / cov.std[k] for i, k in enumerate(keep)], axis=-1)  # (N, 2, P)
    C = cov.matrix[np.ix_(keep, keep)]
    S = np.einsum("nip,pq,njq->nij", J, C, J)
    return np.sqrt(np.clip(np.linalg.eigvalsh(S)[:, -1], 0.0, None))
