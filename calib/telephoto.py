"""How wrong is the seed paper's D = H f / h for this camera? Against exact geometry.

Pure geometry (numpy only). A window band is a vertical segment of height H
whose lower edge is ``bottom_m`` above the rail, at horizontal range D and
azimuth a; its two ends project (with distortion, pitch and roll) to pixels
q_top, q_bottom. The paper's approximation reads ``D_approx = H fy / |q_bottom - q_top|``
(the band's pixel height along its vertical direction). Over every (range,
azimuth) whose band lies in the image, the error is ``D_approx - D``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from calib.camera import CameraModel
from calib.level import project_level_points
from calib.ranging import range_approx_pinhole

__all__ = ["TelephotoError", "approximation_error"]

#: default tolerance: a tenth of the 1.435 m standard gauge, the margin that tells
#: a train on the crossover from one on the next track
GAUGE_M = 1.435
DEFAULT_TOLERANCE_M = 0.1 * GAUGE_M


@dataclass(frozen=True)
class TelephotoError:
    max_abs_rel_error: float
    p95_abs_rel_error: float
    max_abs_error_m: float
    worst_at: dict  # range_m, azimuth_deg, u_px, v_px, height_m
    samples: int
    # for plotting: band centre pixels and the relative error there
    q_centre_px: np.ndarray
    rel_error: np.ndarray
    range_m: np.ndarray


def approximation_error(camera: CameraModel, pitch_rad: float, roll_rad: float, height_above_rail_m: float,
                        bands: list[tuple[float, float]], min_range_m: float, max_range_m: float,
                        n_ranges: int = 120, n_azimuths: int = 121) -> TelephotoError:
    """Error of D = H f / h over the image, for bands ``[(bottom_above_rail_m, window_height_m), ...]``."""
    if not 0 < min_range_m < max_range_m:
        raise ValueError(f"range interval: need 0 < min < max, got {min_range_m}, {max_range_m}")
    w, h = camera.image_size_px
    half_fov = np.arctan((w / 2) / camera.fx) * 1.05
    D, az = np.meshgrid(np.linspace(min_range_m, max_range_m, n_ranges), np.linspace(-half_fov, half_fov, n_azimuths))
    out_rel, out_abs, out_q, out_D, out_h = [], [], [], [], []
    for bottom, H in bands:
        y_top = height_above_rail_m - (bottom + H)
        y_bot = height_above_rail_m - bottom
        top = np.stack([D * np.sin(az), np.full_like(D, y_top), D * np.cos(az)], -1)
        bot = np.stack([D * np.sin(az), np.full_like(D, y_bot), D * np.cos(az)], -1)
        qt = project_level_points(camera, top, pitch_rad, roll_rad)
        qb = project_level_points(camera, bot, pitch_rad, roll_rad)
        inside = np.all(np.isfinite(qt) & np.isfinite(qb), axis=-1)
        for q in (qt, qb):
            inside &= (q[..., 0] >= -0.5) & (q[..., 0] <= w - 0.5) & (q[..., 1] >= -0.5) & (q[..., 1] <= h - 0.5)
        hpx = np.linalg.norm(qb - qt, axis=-1)
        approx = range_approx_pinhole(H, camera.fy, hpx)
        err = approx - D
        out_rel.append((err / D)[inside])
        out_abs.append(err[inside])
        out_q.append(((qt + qb) / 2)[inside])
        out_D.append(D[inside])
        out_h.append(np.full(int(inside.sum()), H))
    rel = np.concatenate(out_rel)
    if rel.size == 0:
        raise ValueError("no band in the range interval falls inside the image: check pitch, range and heights")
    err = np.concatenate(out_abs)
    q = np.concatenate(out_q)
    Ds = np.concatenate(out_D)
    i = int(np.argmax(np.abs(err)))
    u, v = q[i]
    return TelephotoError(float(np.abs(rel).max()), float(np.percentile(np.abs(rel), 95)), float(np.abs(err).max()),
                          {"range_m": float(Ds[i]), "u_px": float(u), "v_px": float(v),
                           "window_height_m": float(np.concatenate(out_h)[i]), "error_m": float(err[i])},
                          int(rel.size), q, rel, Ds)
