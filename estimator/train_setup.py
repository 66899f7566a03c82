"""From a train's config to the estimator's settings (the I/O edge of ranging).

Refuses, with one line naming the file and field, what cannot be ranged
with: no intrinsics, no measured pitch, a pitch measured with other
intrinsics, a target stock missing from the catalogue.
"""

from __future__ import annotations

import numpy as np

from calib.config.fleet import open_train_config, require_camera
from calib.errors import InputError
from estimator.bandgeometry import Calibration
from estimator.pipeline import EstimatorSettings
from estimator.stock import StockCandidate

__all__ = ["calibration_of", "settings_from_train_config"]


def calibration_of(train, file: str) -> Calibration:
    """The ranging calibration of a loaded ``Train`` (refusing what is not calibrated)."""
    c, m = train.camera, train.mounting
    if m.pitch_deg is None:
        raise InputError(f"{file}: mounting.pitch_deg: not measured; run `calib check-pitch --write` first")
    if train.pitch_matches_intrinsics is False:
        raise InputError(f"{file}: mounting.intrinsics_id: the pitch was measured with other intrinsics "
                         f"({m.intrinsics_id}, now {c.intrinsics_id}); run `calib check-pitch --write` again")
    return Calibration(c.camera_model(), float(np.radians(m.pitch_deg)), float(np.radians(m.roll_deg or 0.0)),
                       fx_std_px=c.std.fx if c.std else 0.0, fy_std_px=c.std.fy if c.std else 0.0,
                       dist_std=tuple(c.std.dist) if c.std else (),
                       pitch_std_rad=float(np.radians(m.pitch_std_deg or 0.0)),
                       roll_std_rad=float(np.radians(m.roll_std_deg or 0.0)))


def settings_from_train_config(path, fleet_option=None, **options):
    """``(settings, train)`` for ``estimate run`` from a train config file and its fleet's catalogue."""
    loaded, fleet = open_train_config(path, fleet_option)
    require_camera(loaded)
    train = loaded.model
    cal = calibration_of(train, str(path))
    stocks = []
    for sid in train.target_stocks:
        st = fleet.load_stock(sid).model
        stocks.append(StockCandidate.of(st.stock_id, st))
    settings = EstimatorSettings(cal, tuple(stocks), response_gamma=train.camera.response_gamma,
                                 camera_height_above_rail_m=train.mounting.height_above_rail_m,
                                 camera_height_std_m=train.mounting.height_above_rail_std_m,
                                 pitch_in_service_std_deg=train.mounting.pitch_in_service_std_deg,
                                 max_lateral_offset_m=train.max_lateral_offset_m,
                                 max_track_heading_deg=train.max_track_heading_deg, **options)
    return settings, train
