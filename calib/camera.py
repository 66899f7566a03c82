"""Pinhole camera with OpenCV's lens distortion: project, unproject, undistort.

Pure geometry (numpy only). Conventions (docs/conventions.md): pixel (0, 0) is
the centre of the top-left pixel; camera frame x right, y down, z forward.
Every function broadcasts over leading axes.

Distortion follows OpenCV exactly, for coefficient vectors of length 0, 4, 5,
8 or 12 (k1 k2 p1 p2 [k3 [k4 k5 k6 [s1 s2 s3 s4]]]); with
``r2 = x^2 + y^2`` of the normalized point (x, y)::

    radial = (1 + k1 r2 + k2 r2^2 + k3 r2^3) / (1 + k4 r2 + k5 r2^2 + k6 r2^3)
    x_d = x radial + 2 p1 x y + p2 (r2 + 2 x^2) + s1 r2 + s2 r2^2
    y_d = y radial + p1 (r2 + 2 y^2) + 2 p2 x y + s3 r2 + s4 r2^2
    u = fx x_d + cx,  v = fy y_d + cy

>>> cam = CameraModel(image_size_px=(1280, 720), fx=2950.0, fy=2950.0,
...                   cx=639.5, cy=359.5, dist=(-0.1, 0.0, 0.0, 0.0, 0.0))
>>> q = project_points(cam, [0.0, 0.0, 10.0])
>>> [round(float(c), 6) for c in q]
[639.5, 359.5]
>>> p = unproject_points_z1(cam, [[100.0, 50.0]])
>>> bool(np.allclose(project_points(cam, p), [[100.0, 50.0]], atol=1e-9))
True
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from calib.shapes import as_points

__all__ = [
    "DIST_LENGTHS",
    "CameraModel",
    "distort_normalized",
    "distortion_jacobian",
    "undistort_normalized",
    "project_points",
    "unproject_points_z1",
    "undistort_points_px",
]

#: Distortion vector lengths supported (OpenCV's plain, 5-term, rational, thin prism).
DIST_LENGTHS = (0, 4, 5, 8, 12)


@dataclass(frozen=True)
class CameraModel:
    """Intrinsics of one camera.

    Parameters
    ----------
    image_size_px : (int, int)
        Width and height in pixels.
    fx, fy : float
        Focal lengths in pixels (> 0).
    cx, cy : float
        Principal point in pixels.
    dist : tuple of float
        OpenCV distortion coefficients; length in ``DIST_LENGTHS``.
    """

    image_size_px: tuple[int, int]
    fx: float
    fy: float
    cx: float
    cy: float
    dist: tuple[float, ...] = ()

    def __post_init__(self) -> None:
        w, h = self.image_size_px
        if int(w) <= 0 or int(h) <= 0:
            raise ValueError(f"image_size_px: width and height must be positive, got {self.image_size_px}")
        if not (self.fx > 0 and self.fy > 0):
            raise ValueError(f"fx, fy: focal lengths must be positive, got {self.fx}, {self.fy}")
        if len(self.dist) not in DIST_LENGTHS:
            raise ValueError(f"dist: length must be one of {DIST_LENGTHS}, got {len(self.dist)}")
        if not np.all(np.isfinite([self.fx, self.fy, self.cx, self.cy, *self.dist])):
            raise ValueError("fx, fy, cx, cy, dist: values must be finite")
        object.__setattr__(self, "image_size_px", (int(w), int(h)))
        object.__setattr__(self, "dist", tuple(float(d) for d in self.dist))

    @property
    def K(self) -> np.ndarray:
        """(3, 3) float camera matrix."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def dist_array(self) -> np.ndarray:
        """(n,) float distortion coefficients as OpenCV takes them."""
        return np.asarray(self.dist, dtype=np.float64)


def _coefficients(dist) -> np.ndarray:
    """The 12 coefficients k1 k2 p1 p2 k3 k4 k5 k6 s1 s2 s3 s4, zero-padded."""
    d = np.asarray(dist, dtype=np.float64).ravel()
    if d.size not in DIST_LENGTHS:
        raise ValueError(f"dist: length must be one of {DIST_LENGTHS}, got {d.size}")
    out = np.zeros(12)
    out[: d.size] = d
    return out


def _distort_parts(c: np.ndarray, x: np.ndarray, y: np.ndarray, jacobian: bool):
    """Distorted (xd, yd), and with ``jacobian`` also (j00, j01, j10, j11, radial)."""
    k1, k2, p1, p2, k3, k4, k5, k6, s1, s2, s3, s4 = c
    xx, yy, xy2 = x * x, y * y, 2.0 * x * y
    r2 = xx + yy
    num = 1 + r2 * (k1 + r2 * (k2 + r2 * k3))
    rational = bool(k4 or k5 or k6)
    den = 1 + r2 * (k4 + r2 * (k5 + r2 * k6)) if rational else 1.0
    radial = num / den if rational else num
    prism = bool(s1 or s2 or s3 or s4)
    xd = x * radial + p1 * xy2 + p2 * (r2 + 2 * xx)
    yd = y * radial + p1 * (r2 + 2 * yy) + p2 * xy2
    if prism:
        xd = xd + r2 * (s1 + s2 * r2)
        yd = yd + r2 * (s3 + s4 * r2)
    if not jacobian:
        return xd, yd
    dnum = k1 + r2 * (2 * k2 + 3 * k3 * r2)
    if rational:
        dden = k4 + r2 * (2 * k5 + 3 * k6 * r2)
        dradial = (dnum * den - num * dden) / (den * den)  # d radial / d r2
    else:
        dradial = dnum
    two_dr = 2.0 * dradial
    cross = xy2 * dradial + 2 * (p1 * x + p2 * y)
    j00 = radial + xx * two_dr + 2 * p1 * y + 6 * p2 * x
    j11 = radial + yy * two_dr + 6 * p1 * y + 2 * p2 * x
    j01 = cross
    j10 = cross
    if prism:
        px, py = 2 * (s1 + 2 * s2 * r2), 2 * (s3 + 2 * s4 * r2)  # 2 d(s r2 + s' r2^2)/d r2
        j00, j01 = j00 + x * px, j01 + y * px
        j10, j11 = j10 + x * py, j11 + y * py
    return xd, yd, j00, j01, j10, j11, radial


def distort_normalized(dist, xy) -> np.ndarray:
    """Apply OpenCV distortion to normalized (z = 1) image points.

    Parameters
    ----------
    dist : (n,) float, n in DIST_LENGTHS
    xy : (..., 2) float
        Undistorted normalized coordinates.

    Returns
    -------
    xy_d : (..., 2) float
        Distorted normalized coordinates.
    """
    xy = as_points(xy, 2, "xy")
    xd, yd = _distort_parts(_coefficients(dist), xy[..., 0], xy[..., 1], jacobian=False)
    return np.stack(np.broadcast_arrays(xd, yd), axis=-1)


def distortion_jacobian(dist, xy) -> np.ndarray:
    """Jacobian of ``distort_normalized`` with respect to the undistorted point.

    Parameters
    ----------
    dist : (n,) float
    xy : (..., 2) float

    Returns
    -------
    J : (..., 2, 2) float
        ``J[..., i, j] = d xy_d[i] / d xy[j]``.
    """
    xy = as_points(xy, 2, "xy")
    _, _, j00, j01, j10, j11, _ = _distort_parts(_coefficients(dist), xy[..., 0], xy[..., 1], jacobian=True)
    j00, j01, j10, j11 = np.broadcast_arrays(j00, j01, j10, j11)
    return np.stack([np.stack([j00, j01], -1), np.stack([j10, j11], -1)], -2)


def undistort_normalized(dist, xy_d, *, iterations: int = 30, tol: float = 1e-14) -> np.ndarray:
    """Invert ``distort_normalized`` by Newton's method.

    Converges to machine precision wherever the distortion map is locally
    invertible (inside the image for any physical lens). Points with no
    physical inverse come back as NaN rather than as a wrong answer.

    Parameters
    ----------
    dist : (n,) float
    xy_d : (..., 2) float
        Distorted normalized coordinates.

    Returns
    -------
    xy : (..., 2) float
        Undistorted normalized coordinates.
    """
    xy_d = as_points(xy_d, 2, "xy_d")
    c = _coefficients(dist)
    if not np.any(c):
        return xy_d.copy()
    tx, ty = xy_d[..., 0], xy_d[..., 1]
    x, y = tx.copy(), ty.copy()
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        for _ in range(iterations):
            xd, yd, j00, j01, j10, j11, radial = _distort_parts(c, x, y, jacobian=True)
            rx, ry = xd - tx, yd - ty
            det = j00 * j11 - j01 * j10
            worst = np.nanmax(np.maximum(np.abs(rx), np.abs(ry)), initial=0.0)
            if worst < tol:
                break
            x = x - (j11 * rx - j01 * ry) / det
            y = y - (j00 * ry - j10 * rx) / det
        else:
            xd, yd, j00, j01, j10, j11, radial = _distort_parts(c, x, y, jacobian=True)
            rx, ry = xd - tx, yd - ty
            det = j00 * j11 - j01 * j10
    # A solution counts only on the lens's own sheet: the radial factor stays
    # positive and the map keeps its orientation (det J > 0). Beyond the fold
    # of a barrel lens a numerical "inverse" exists, but no light goes there.
    good = (np.maximum(np.abs(rx), np.abs(ry)) < 1e-10) & (det > 0) & (radial > 0)
    out = np.stack([x, y], axis=-1)
    out[~good] = np.nan
    return out


def project_points(camera: CameraModel, p_cam) -> np.ndarray:
    """Project camera-frame points to distorted pixels.

    Parameters
    ----------
    camera : CameraModel
    p_cam : (..., 3) float
        Points in the camera frame (metres, any unit works).

    Returns
    -------
    q_px : (..., 2) float
        Pixel coordinates; NaN for points with z <= 0 (behind the camera).
    """
    p_cam = as_points(p_cam, 3, "p_cam")
    z = p_cam[..., 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        xy = p_cam[..., :2] / z[..., None]
    xy = np.where((z > 0)[..., None], xy, np.nan)
    xy_d = distort_normalized(camera.dist, xy)
    return np.stack([camera.fx * xy_d[..., 0] + camera.cx, camera.fy * xy_d[..., 1] + camera.cy], axis=-1)


def _normalize_px(camera: CameraModel, q_px) -> np.ndarray:
    q_px = as_points(q_px, 2, "q_px")
    return np.stack([(q_px[..., 0] - camera.cx) / camera.fx, (q_px[..., 1] - camera.cy) / camera.fy], axis=-1)


def unproject_points_z1(camera: CameraModel, q_px) -> np.ndarray:
    """Rays through distorted pixels, as camera-frame points on the plane z = 1.

    Parameters
    ----------
    camera : CameraModel
    q_px : (..., 2) float

    Returns
    -------
    p_z1 : (..., 3) float
        ``(x, y, 1)`` with ``project_points(camera, p_z1) == q_px``.
    """
    xy = undistort_normalized(camera.dist, _normalize_px(camera, q_px))
    return np.concatenate([xy, np.ones(xy.shape[:-1] + (1,))], axis=-1)


def undistort_points_px(camera: CameraModel, q_px) -> np.ndarray:
    """Distorted pixels to the pixels an ideal pinhole with the same K would see.

    Parameters
    ----------
    camera : CameraModel
    q_px : (..., 2) float

    Returns
    -------
    q_undist_px : (..., 2) float
    """
    xy = undistort_normalized(camera.dist, _normalize_px(camera, q_px))
    return np.stack([camera.fx * xy[..., 0] + camera.cx, camera.fy * xy[..., 1] + camera.cy], axis=-1)

