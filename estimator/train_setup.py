"""From a train's config to the estimator's settings (the I/O edge of ranging).

Refuses, with one line naming the file and field, what cannot be ranged
with: no intrinsics, no measured pitch, a pitch measured with other
intrinsics, a target stock missing from the catalogue.
"""

from __future__ import annotations

import numpy as np

import dataclasses
import hashlib
import re
from dataclasses import dataclass

from calib.config.files import load_line, read_config_text
from calib.config.fleet import open_train_config, require_camera
from calib.covariance import ParameterCovariance
from calib.errors import InputError
from calib.track_geometry import CameraOnTrack
from estimator.bandgeometry import Calibration
from estimator.odometry import Odometry, read_odometry
from estimator.pipeline import EstimatorSettings
from estimator.plausibility import TrackSides
from estimator.stock import StockCandidate
from estimator.zones import ZoneDecider, ZoneSpec, ZoneView

__all__ = ["AT_PATTERN", "CameraPlacer", "calibration_of", "camera_placer_of", "settings_from_train_config",
           "track_sides_of", "zone_decider_of"]

CAR_END_M = 2.0  # a car's body beyond its first and last windows, each end, where the stock gives no car length

#: ``--at TRACK:CHAINAGE_M[:up|down]``: where the camera train stands, and which way it faces
AT_PATTERN = re.compile(r"^(?P<track>[^:]+):(?P<chainage>[-+]?[0-9]*\.?[0-9]+(?:[eE][-+]?[0-9]+)?)(?::(?P<facing>up|down))?$")


def calibration_of(train, file: str) -> Calibration:
    """The ranging calibration of a loaded ``Train`` (refusing what is not calibrated)."""
    c, m = train.camera, train.mounting
    if m.pitch_deg is None:
        raise InputError(f"{file}: mounting.pitch_deg: not measured; run `calib check-pitch --write` first")
    if train.pitch_matches_intrinsics is False:
        raise InputError(f"{file}: mounting.intrinsics_id: the pitch was measured with other intrinsics "
                         f"({m.intrinsics_id}, now {c.intrinsics_id}); run `calib check-pitch --write` again")
    return Calibration(c.camera_model(), float(np.radians(m.pitch_deg)), float(np.radians(m.roll_deg or 0.0)),
                       covariance=calibration_covariance(c, m))


def calibration_covariance(camera, mounting) -> ParameterCovariance:
    """The covariance ranging uses: the mounting's joint one (intrinsics with the pitch measured with
    them), else the camera's with the pitch and roll sigmas beside it, uncorrelated, less the principal
    point (a pitch measured before version 4 holds cy's part in its sigma already)."""
    if mounting.covariance is not None:
        return mounting.covariance.parameter_covariance()
    intr = camera.covariance.parameter_covariance() if camera.covariance else ParameterCovariance((), np.zeros((0, 0)))
    rest = [k for k, name in enumerate(intr.names) if name not in ("cx", "cy")]
    intr = ParameterCovariance(tuple(intr.names[k] for k in rest), intr.matrix[np.ix_(rest, rest)])
    n = len(intr.names)
    matrix = np.zeros((n + 2, n + 2))
    matrix[:n, :n] = intr.matrix
    matrix[n, n] = np.radians(mounting.pitch_std_deg or 0.0) ** 2
    matrix[n + 1, n + 1] = np.radians(mounting.roll_std_deg or 0.0) ** 2
    return ParameterCovariance(intr.names + ("pitch", "roll"), matrix)


def track_sides_of(line_path, at: str, mounting) -> tuple[TrackSides, dict]:
    """The line's tracks seen from the camera standing at ``at`` (``TRACK:CHAINAGE_M[:up|down]``), and the
    line's record (``line_id``, ``sha256`` of the file, where the camera stands)."""
    m = AT_PATTERN.match(at)
    if m is None:
        raise ValueError(f"--at: expected TRACK:CHAINAGE_M or TRACK:CHAINAGE_M:up|down, got {at!r}")
    line = load_line(line_path).model
    ids = [t.track_id for t in line.tracks]
    if m["track"] not in ids:
        raise InputError(f"{line_path}: tracks: no track {m['track']!r} (named by --at; tracks: {', '.join(ids)})")
    track = line.track(m["track"])
    chainage = float(m["chainage"])
    if not track.start_chainage_m <= chainage <= track.end_chainage_m:
        raise InputError(f"{line_path}: tracks[{ids.index(track.track_id)}]: --at chainage {chainage:g} m lies off track "
                         f"{track.track_id!r} ({track.start_chainage_m:g} to {track.end_chainage_m:g} m)")
    up = m["facing"] != "down"
    camera = CameraOnTrack.on(track.path(), chainage, up, mounting.lateral_offset_m, float(np.radians(mounting.yaw_deg)))
    sides = TrackSides(camera, tuple((t.track_id, t.path()) for t in line.tracks), mounting.lateral_offset_std_m,
                       float(np.radians(mounting.yaw_std_deg)),
                       occluders=tuple(tuple((p.x_m, p.y_m) for p in o.footprint) for o in line.occluders),
                       joins=line.joins())
    digest = hashlib.sha256(read_config_text(line_path).encode("utf-8")).hexdigest()
    return sides, {"line_id": line.line_id, "sha256": digest, "track": track.track_id, "chainage_m": chainage,
                   "facing": "up" if up else "down"}


def settings_from_train_config(path, fleet_option=None, line=None, at=None, **options):
    """``(settings, train, line_record)`` for ``estimate run`` from a train config file and its fleet's
    catalogue; with ``line`` (a line file) and ``at`` (where the camera stands on it) the lateral check
    takes the line's tracks (``line_record``: the line's id and hash; None without)."""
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
    record = None
    if line is not None:
        sides, record = track_sides_of(line, at, train.mounting)
        settings = dataclasses.replace(settings, line=sides)
    return settings, train, record


def zone_decider_of(line_path, settings: EstimatorSettings, conditions_shown) -> ZoneDecider:
    """The line's protected zones as seen by the camera where ``settings.line`` places it: each zone's view
    (the train config's first target stock's window heights; its fixed occluders), the footprint of a car
    (the longest and widest of the target stocks), and the lights the segmenter is shown to handle."""
    line = load_line(line_path).model
    sides = settings.line
    paths = dict(sides.tracks)
    stock = settings.stocks[0]
    lengths = [c.car_length_m or (c.band_length_m or 18.0) + 2 * CAR_END_M for c in settings.stocks]
    halves = [c.body_width_m / 2 for c in settings.stocks if c.body_width_m is not None] or [1.55]
    occluders = tuple((o.occluder_id, np.array([(p.x_m, p.y_m) for p in o.footprint]), o.top_m) for o in line.occluders)
    specs = [ZoneSpec(z.zone_id, z.ground_polygon(paths)) for z in line.zones]
    intervals = {spec.zone_id: ZoneView.track_intervals(spec, sides.tracks, max(halves)) for spec in specs} \
        if sides is not None else {}

    def views_at(place: TrackSides) -> list[ZoneView]:
        return [ZoneView.build(spec, place, settings.calibration, settings.camera_height_above_rail_m,
                               stock.window_bottom_above_rail_m, stock.window_height_m, max(halves), occluders,
                               intervals=intervals.get(spec.zone_id)) for spec in specs]

    return ZoneDecider(views_at(sides), sides, max(lengths), max(halves), tuple(conditions_shown), views_at=views_at)


@dataclass(frozen=True)
class CameraPlacer:
    """Where the camera is at each frame of a moving camera train: its track and facing from ``--at``, its
    chainage from the odometry (``estimator.odometry``), its mounting's offset and yaw as ``--at`` places them."""

    sides: TrackSides  # the line seen from ``--at`` (its tracks, the mounting's sigmas)
    track_id: str
    facing_up: bool
    lateral_offset_m: float
    yaw_rad: float
    odometry: Odometry

    def at(self, time_s: float | None) -> tuple[TrackSides | None, str | None]:
        """The line seen from where the camera was at ``time_s`` (video clock), or None and why not known."""
        if time_s is None:
            return None, "the frame has no time: where the camera was is not known (give --fps for images)"
        fix = self.odometry.at(time_s)
        if isinstance(fix, str):
            return None, f"where the camera was is not known: {fix}"
        path = dict(self.sides.tracks)[self.track_id]
        if not path.chainage0_m <= fix.chainage_m <= path.chainage_end_m:
            return None, (f"the odometry's chainage {fix.chainage_m:.1f} m lies off track {self.track_id} "
                          f"({path.chainage0_m:g} to {path.chainage_end_m:g} m)")
        camera = CameraOnTrack.on(path, fix.chainage_m, self.facing_up, self.lateral_offset_m, self.yaw_rad)
        # the odometry's sigma moves the camera along its track: every observation's chainage with it
        return dataclasses.replace(self.sides, camera=camera, along_std_m=fix.chainage_sigma_m), None


def camera_placer_of(line_path, at: str, mounting, odometry_path, clock_offset_s: float,
                     chainage_sigma_m: float) -> CameraPlacer:
    """The camera's place at each frame from ``--at`` (its track, facing, and, for speed odometry, the start
    chainage) and the odometry file (``estimator.odometry.read_odometry``)."""
    sides, record = track_sides_of(line_path, at, mounting)
    m = AT_PATTERN.match(at)
    odo = read_odometry(odometry_path, record["chainage_m"], chainage_sigma_m, clock_offset_s)
    return CameraPlacer(sides, record["track"], m["facing"] != "down", mounting.lateral_offset_m,
                        float(np.radians(mounting.yaw_deg)), odo)
