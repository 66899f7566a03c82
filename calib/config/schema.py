"""The one place every config field is defined.

Three kinds of file live in a fleet directory (docs/configuration.md):

- ``rolling_stock/<stock_id>.yaml``: a ``RollingStock``;
- ``trains/<train_id>.yaml``: a ``Train`` (its camera and mounting);
- ``targets/<name>.yaml``: a calibration target in Kalibr's format
  (``AprilGridTarget``, ``CheckerboardTarget``) or ``CharucoTarget``;
- ``lines/<line_id>.yaml``: a ``Line`` (track geometry in a local ground frame,
  turnouts, protected zones, fixed occluders).

Loader, writer, template, JSON Schema, reference docs and validation all derive
from these declarations (``calib.config.fields``). Units are in the names
(``_m``, ``_deg``, ``_px``) except in Kalibr's own target keys, kept as Kalibr
writes them so users' files load unchanged.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass

import numpy as np

from calib.camera import DIST_LENGTHS, CameraModel
from calib.covariance import INTRINSIC_NAMES, ParameterCovariance
from calib.track_geometry import TrackPath, band_polygon, join_at, polygon_is_simple, wrap_angle
from calib.config.fields import Model, spec_field

__all__ = [
    "SCHEMA_VERSION",
    "ID_PATTERN",
    "WriteRecord",
    "RollingStock",
    "Covariance",
    "COVARIANCE_PARAMETERS",
    "SOURCE_KINDS",
    "TYPICAL_TOLERANCE_M",
    "Camera",
    "Mounting",
    "HistoryEntry",
    "Train",
    "AprilGridTarget",
    "CheckerboardTarget",
    "CharucoTarget",
    "TARGET_TYPES",
    "GroundPoint",
    "TrackPiece",
    "Track",
    "Turnout",
    "Zone",
    "FixedOccluder",
    "Line",
    "ARUCO_DICTIONARIES",
    "MIGRATIONS",
]

#: Version of the file formats written by this code. Older files are migrated
#: on load by the functions in ``MIGRATIONS``; newer ones are refused.
SCHEMA_VERSION = 4

ID_PATTERN = r"[A-Za-z0-9][A-Za-z0-9_.-]{0,63}"
_ID_HELP = "must be 1-64 letters, digits, '_', '-' or '.', starting with a letter or digit"


def _version_field():
    return spec_field("file format version", default=SCHEMA_VERSION, ge=1)


def _id_field(help: str):
    return spec_field(help, pattern=ID_PATTERN, pattern_help=_ID_HELP)


@dataclass(frozen=True, kw_only=True)
class WriteRecord(Model):
    """When and by which command a file was last written."""

    at: str = spec_field("UTC time of the write", timestamp=True)
    command: str = spec_field("the command line that wrote it")


# ------------------------------------------------------------ rolling stock

SOURCE_KINDS = ("drawing", "measured", "typical")
#: the least tolerance a figure whose source is "typical" (not the vehicle's drawing, not measured on it)
#: is given: metro cars differ by this much from one builder's figure to another's
TYPICAL_TOLERANCE_M = {"window_height": 0.03, "window_bottom_above_rail": 0.10, "window_width": 0.10,
                       "window_pitch": 0.05, "window_corner_radius": 0.06}


@dataclass(frozen=True, kw_only=True)
class RollingStock(Model):
    """One type of rolling stock: the window geometry ranging relies on."""

    schema_version: int = _version_field()
    stock_id: str = _id_field("stock id; must match the file name")
    name: str = spec_field("human-readable name")
    window_height_m: float = spec_field("height of a side window (the ranging scale)", unit="m", ge=0.2, le=2.5)
    windows_per_car: int = spec_field("side windows per car on one side", default=9, ge=1, le=40)
    window_bottom_above_rail_m: float | None = spec_field(
        "height of the window's lower edge above the rail top", default=None, unit="m", ge=0.3, le=4.0)
    window_width_m: float | None = spec_field("width of one side window", default=None, unit="m", gt=0.1, le=3.0)
    window_pitch_m: float | None = spec_field(
        "centre-to-centre spacing of neighbouring windows", default=None, unit="m", gt=0.1, le=5.0)
    window_corner_radius_m: float | None = spec_field(
        "radius of the window's rounded corners (ranging corrects the edges they pull in)", default=None, unit="m",
        ge=0.0, le=0.5)
    car_length_m: float | None = spec_field("length of one car over couplers", default=None, unit="m", ge=5.0, le=40.0)
    body_width_m: float | None = spec_field(
        "width of the car body at the windows (version 3): where its side lies beside its track's centre line; "
        "absent: the estimator allows any metro body's, 2.4 to 3.4 m", default=None, unit="m", ge=1.5, le=4.5)
    # as-built tolerances (version 2): how far a car of this stock may differ from the figures above; the
    # estimator's plausibility checks (docs/estimator.md) allow them on top of what it measures
    window_height_tol_m: float = spec_field(
        "tolerance of window_height_m: as built, the windows' height lies within this of it", default=0.01, unit="m",
        ge=0.0, le=0.2)
    window_bottom_above_rail_tol_m: float = spec_field(
        "tolerance of window_bottom_above_rail_m (wheel wear, load on the suspension)", default=0.06, unit="m",
        ge=0.0, le=0.5)
    window_width_tol_m: float = spec_field("tolerance of window_width_m", default=0.02, unit="m", ge=0.0, le=0.5)
    window_pitch_tol_m: float = spec_field("tolerance of window_pitch_m", default=0.01, unit="m", ge=0.0, le=0.5)
    window_corner_radius_tol_m: float = spec_field("tolerance of window_corner_radius_m", default=0.02, unit="m",
                                                   ge=0.0, le=0.2)
    # where each toleranced figure comes from (version 4): a "typical" figure's tolerance is taken as at least
    # TYPICAL_TOLERANCE_M's (docs/configuration.md, "Stock tolerances"), whatever the file states
    window_height_source: str = spec_field("kind of source of window_height_m and its tolerance", default="typical",
                                           choices=("drawing", "measured", "typical"))
    window_bottom_above_rail_source: str = spec_field("kind of source of window_bottom_above_rail_m",
                                                      default="typical", choices=("drawing", "measured", "typical"))
    window_width_source: str = spec_field("kind of source of window_width_m", default="typical",
                                          choices=("drawing", "measured", "typical"))
    window_pitch_source: str = spec_field("kind of source of window_pitch_m", default="typical",
                                          choices=("drawing", "measured", "typical"))
    window_corner_radius_source: str = spec_field("kind of source of window_corner_radius_m", default="typical",
                                                  choices=("drawing", "measured", "typical"))
    source: str | None = spec_field("where the figures come from (drawing, paper, measurement)", default=None)
    notes: str | None = spec_field("free text", default=None)
    last_write: WriteRecord | None = spec_field("written by the tools", default=None, managed=True)

    def tolerance_m(self, figure: str) -> float:
        """The tolerance ranging allows ``figure`` (e.g. ``"window_height"``): the file's, and for a figure
        whose source is "typical" at least ``TYPICAL_TOLERANCE_M[figure]``."""
        tol = float(getattr(self, f"{figure}_tol_m"))
        if getattr(self, f"{figure}_source") == "typical":
            tol = max(tol, TYPICAL_TOLERANCE_M[figure])
        return tol

    def check(self):
        if (self.window_corner_radius_m is not None and self.window_width_m is not None
                and 2 * self.window_corner_radius_m > min(self.window_width_m, self.window_height_m)):
            yield "window_corner_radius_m", (f"must be at most half the window's width and height "
                                             f"({min(self.window_width_m, self.window_height_m) / 2:g} m), "
                                             f"got {self.window_corner_radius_m}")
        if self.window_width_m is not None and self.window_pitch_m is not None and self.window_pitch_m < self.window_width_m:
            yield "window_pitch_m", f"must be at least window_width_m ({self.window_width_m} m), got {self.window_pitch_m}"
        if self.window_pitch_m is not None and self.car_length_m is not None:
            span = self.window_pitch_m * (self.windows_per_car - 1)
            if span >= self.car_length_m:
                yield "window_pitch_m", (f"{self.windows_per_car} windows at {self.window_pitch_m} m spacing "
                                         f"span {span:.2f} m, longer than car_length_m ({self.car_length_m} m)")


# ------------------------------------------------------------------ trains


#: what a calibration's covariance may hold: the intrinsics (OpenCV's order) and the mounting's pitch and roll
COVARIANCE_PARAMETERS = INTRINSIC_NAMES + ("pitch_deg", "roll_deg")


@dataclass(frozen=True, kw_only=True)
class Covariance(Model):
    """A calibration's uncertainty (version 4): one sigma per parameter and the correlations between them."""

    parameters: tuple[str, ...] = spec_field(
        "the parameters, in order: of fx fy cx cy k1 k2 p1 p2 k3 k4 k5 k6 those the distortion model left free, "
        "and pitch_deg roll_deg where the pitch was measured with these intrinsics", choices=COVARIANCE_PARAMETERS,
        min_items=1)
    std: tuple[float, ...] = spec_field(
        "one sigma of each parameter, in its unit (fx fy cx cy: px; distortion coefficients: none; pitch, roll: deg)",
        ge=0.0)
    correlation: tuple[float, ...] = spec_field(
        "correlation coefficients above the diagonal, row by row: (1,2) (1,3) ... (1,P) (2,3) ... (P-1,P); "
        "empty: uncorrelated", default=(), ge=-1.0, le=1.0)

    def check(self):
        n = len(self.parameters)
        if len(set(self.parameters)) != n:
            yield "parameters", f"lists a parameter twice: {list(self.parameters)}"
            return
        if len(self.std) != n:
            yield "std", f"must have one entry per parameter ({n}), got {len(self.std)}"
            return
        if self.correlation and len(self.correlation) != n * (n - 1) // 2:
            yield "correlation", (f"must have {n * (n - 1) // 2} entries ({n} parameters: those above the diagonal) "
                                  f"or none, got {len(self.correlation)}")
            return
        if np.linalg.eigvalsh(self.correlation_matrix).min() < -1e-6:
            yield "correlation", "is not a correlation matrix (not positive semi-definite): copy it whole or not at all"

    @property
    def correlation_matrix(self) -> np.ndarray:
        n = len(self.parameters)
        c = np.eye(n)
        if self.correlation:
            iu = np.triu_indices(n, 1)
            c[iu] = self.correlation
            c[(iu[1], iu[0])] = self.correlation
        return c

    def sigma(self, name: str) -> float:
        return float(self.std[self.parameters.index(name)]) if name in self.parameters else 0.0

    def as_dict(self) -> dict:
        """As the commands' JSON reports it (the file's fields)."""
        return {"parameters": list(self.parameters), "std": list(self.std), "correlation": list(self.correlation)}

    def parameter_covariance(self) -> ParameterCovariance:
        """As ``calib.covariance.ParameterCovariance``: pitch and roll named "pitch", "roll", in radians."""
        names = tuple({"pitch_deg": "pitch", "roll_deg": "roll"}.get(p, p) for p in self.parameters)
        std = [np.radians(v) if p.endswith("_deg") else v for p, v in zip(self.parameters, self.std)]
        return ParameterCovariance.from_std_correlation(names, std, self.correlation_matrix)

    @classmethod
    def of(cls, cov: ParameterCovariance) -> "Covariance":
        """From ``calib.covariance.ParameterCovariance`` (pitch, roll in radians), rounded for the file."""
        params = tuple({"pitch": "pitch_deg", "roll": "roll_deg"}.get(p, p) for p in cov.names)
        std = [float(np.degrees(v)) if p.endswith("_deg") else float(v) for p, v in zip(params, cov.std)]
        corr = cov.correlation[np.triu_indices(len(params), 1)]
        return cls(parameters=params, std=tuple(float(f"{v:.6g}") for v in std),
                   correlation=tuple(round(float(v), 6) for v in corr))


@dataclass(frozen=True, kw_only=True)
class Camera(Model):
    """Intrinsics of the train's ranging camera and how they were calibrated."""

    image_size: tuple[int, ...] = spec_field("image width, height", unit="px", lengths=(2,), gt=0)
    fx: float = spec_field("focal length along x", unit="px", gt=0.0)
    fy: float = spec_field("focal length along y", unit="px", gt=0.0)
    cx: float = spec_field("principal point x (pixel 0 = centre of the first column)", unit="px")
    cy: float = spec_field("principal point y (pixel 0 = centre of the first row)", unit="px")
    dist: tuple[float, ...] = spec_field(
        "OpenCV distortion k1 k2 p1 p2 [k3 [k4 k5 k6 [s1 s2 s3 s4]]]", default=(), lengths=DIST_LENGTHS)
    rms_px: float | None = spec_field("reprojection RMS of the calibration", default=None, unit="px", ge=0.0)
    views: int | None = spec_field("views used by the calibration", default=None, ge=0)
    target: str | None = spec_field("calibration target (name in targets/ or a file)", default=None)
    calibrated_at: str | None = spec_field("UTC time of the calibration", default=None, timestamp=True)
    tool_version: str | None = spec_field("version of the tool that calibrated", default=None)
    covariance: Covariance | None = spec_field(
        "the intrinsics' uncertainty as the calibration estimated it (version 4; replaces std)", default=None)
    response_gamma: float = spec_field(
        "tone curve of the camera's 8-bit output: linear intensity = (pixel / 255) ** response_gamma; "
        "1 for a linear camera (sub-pixel edges are located on linear intensity)", default=2.2, gt=0.3, le=4.0)

    def check(self):
        w, h = self.image_size
        for name, v, size in (("cx", self.cx, w), ("cy", self.cy, h)):
            if not -0.5 <= v <= size - 0.5:
                yield name, f"must lie inside the image (-0.5 to {size - 0.5} px), got {v}"
        if self.covariance is not None:
            extra = [p for p in self.covariance.parameters
                     if p.endswith("_deg") or (p in INTRINSIC_NAMES[4:] and INTRINSIC_NAMES.index(p) - 4 >= len(self.dist))]
            if extra:
                yield "covariance.parameters", (f"{', '.join(extra)}: not parameters of these intrinsics "
                                                f"({len(self.dist)} distortion coefficients; pitch and roll belong "
                                                "in mounting.covariance)")

    def camera_model(self) -> CameraModel:
        """These intrinsics as the geometry's ``calib.camera.CameraModel``."""
        return CameraModel(tuple(self.image_size), self.fx, self.fy, self.cx, self.cy, tuple(self.dist))

    @property
    def intrinsics_id(self) -> str:
        """A short fingerprint of the intrinsics (image size, K, distortion).

        A pitch is only meaningful with the intrinsics it was measured with:
        ``Mounting.intrinsics_id`` records this value, and any change of the
        intrinsics, by a tool or by hand, changes it.
        """
        payload = json.dumps([list(self.image_size), self.fx, self.fy, self.cx, self.cy, list(self.dist)])
        return hashlib.sha256(payload.encode()).hexdigest()[:12]


@dataclass(frozen=True, kw_only=True)
class Mounting(Model):
    """How the camera sits on the train: nominal and measured pitch and roll."""

    nominal_pitch_deg: float = spec_field("design pitch, positive = optical axis below the horizon", default=8.0,
                                          unit="deg", abs_lt=45.0)
    pitch_tolerance_deg: float = spec_field("allowed |measured - nominal| pitch", default=0.5, unit="deg",
                                            gt=0.0, le=10.0)
    pitch_deg: float | None = spec_field("measured pitch", default=None, unit="deg", abs_lt=45.0)
    pitch_std_deg: float | None = spec_field("std dev of the measured pitch", default=None, unit="deg", ge=0.0)
    roll_deg: float | None = spec_field("measured roll, positive = image's right side down", default=None,
                                        unit="deg", abs_lt=45.0)
    roll_std_deg: float | None = spec_field("std dev of the measured roll", default=None, unit="deg", ge=0.0)
    height_above_rail_m: float | None = spec_field("optical centre above the rail top", default=None, unit="m",
                                                   ge=0.5, le=6.0)
    height_above_rail_std_m: float = spec_field(
        "how far the optical centre's height moves in service, one sigma (suspension, wheel wear); "
        "the estimator's height check allows it", default=0.05, unit="m", ge=0.0, le=0.5)
    pitch_in_service_std_deg: float = spec_field(
        "how far the camera's pitch moves in service, one sigma (the body on its suspension: braking, load; "
        "a change of gradient); the estimator's height check allows it times the range", default=0.1, unit="deg",
        ge=0.0, le=2.0)
    lateral_offset_m: float = spec_field(
        "the optical centre's offset from its own track's centre line (version 3), positive to the right "
        "(level frame X)", default=0.0, unit="m", abs_lt=3.0)
    lateral_offset_std_m: float = spec_field("std dev of lateral_offset_m (its measurement and the body's sway)",
                                             default=0.03, unit="m", ge=0.0, le=1.0)
    yaw_deg: float = spec_field(
        "the optical axis's heading against its own track's direction of travel (version 3), positive to the "
        "right", default=0.0, unit="deg", abs_lt=30.0)
    yaw_std_deg: float = spec_field("std dev of yaw_deg (its measurement and the body's yaw on its bogies)",
                                    default=0.2, unit="deg", ge=0.0, le=5.0)
    method: str | None = spec_field("how pitch and roll were measured", default=None,
                                    choices=("plumb", "level", "manual"))
    measured_at: str | None = spec_field("UTC time of the pitch measurement", default=None, timestamp=True)
    intrinsics_id: str | None = spec_field("camera.intrinsics_id the pitch was measured with", default=None)
    covariance: Covariance | None = spec_field(
        "the intrinsics and pitch_deg, roll_deg together as measured with them (version 4): the pitch "
        "absorbs most of an error of cy, so the two are correlated; ranging uses it in place of "
        "camera.covariance and the sigmas above", default=None)

    def check(self):
        if self.covariance is not None and not {"pitch_deg", "roll_deg"} <= set(self.covariance.parameters):
            yield "covariance.parameters", "must include pitch_deg and roll_deg (the intrinsics' alone: camera.covariance)"
        if (self.pitch_deg is None) != (self.roll_deg is None):
            yield ("roll_deg" if self.roll_deg is None else "pitch_deg"), "pitch_deg and roll_deg are measured together: set both or neither"

    @property
    def pitch_measured(self) -> bool:
        return self.pitch_deg is not None

    @property
    def pitch_within_tolerance(self) -> bool | None:
        if self.pitch_deg is None:
            return None
        return abs(self.pitch_deg - self.nominal_pitch_deg) <= self.pitch_tolerance_deg


@dataclass(frozen=True, kw_only=True)
class HistoryEntry(Model):
    """A calibration the train had before, kept when it was replaced."""

    replaced_at: str = spec_field("UTC time it was replaced", timestamp=True)
    replaced_by: str = spec_field("the command that replaced it")
    camera: Camera | None = spec_field("the intrinsics then (absent: uncalibrated)", default=None)
    mounting: Mounting | None = spec_field("the mounting then", default=None)


@dataclass(frozen=True, kw_only=True)
class Train(Model):
    """One train's ranging camera: intrinsics, mounting, stocks it ranges against."""

    schema_version: int = _version_field()
    train_id: str = _id_field("train id; must match the file name")
    stock: str = _id_field("this train's own stock (rolling_stock/<id>.yaml)")
    target_stocks: tuple[str, ...] = spec_field("stocks this train may range against", min_items=1,
                                                pattern=ID_PATTERN, pattern_help=_ID_HELP)
    description: str | None = spec_field("free text", default=None)
    camera: Camera | None = spec_field("intrinsics; absent until calibrated", default=None)
    mounting: Mounting = spec_field("camera mounting", default_factory=Mounting)
    max_lateral_offset_m: float = spec_field(
        "farthest left or right of the camera a target's side can be (level frame X at the band): no track "
        "lies beyond; a band ranged farther out is rejected", default=8.0, unit="m", gt=0.0, le=50.0)
    max_track_heading_deg: float = spec_field(
        "the steepest a track in this train's area diverges from its own (a 1:9 turnout: 6.3 deg): at depth Z a "
        "target's side may lie max_lateral_offset_m + Z tan(this) to either side", default=8.0, unit="deg",
        ge=0.0, le=45.0)
    history: tuple[HistoryEntry, ...] = spec_field("earlier calibrations, oldest first", default=(), managed=True)
    last_write: WriteRecord | None = spec_field("written by the tools", default=None, managed=True)

    def check(self):
        if len(set(self.target_stocks)) != len(self.target_stocks):
            yield "target_stocks", f"lists a stock twice: {list(self.target_stocks)}"

    @property
    def calibrated(self) -> bool:
        return self.camera is not None

    @property
    def pitch_matches_intrinsics(self) -> bool | None:
        """Whether the measured pitch belongs to the current intrinsics (None: nothing to compare)."""
        if self.camera is None or self.mounting.pitch_deg is None:
            return None
        return self.mounting.intrinsics_id == self.camera.intrinsics_id


# ----------------------------------------------------------------- targets

ARUCO_DICTIONARIES = tuple(
    f"DICT_{n}X{n}_{k}" for n in (4, 5, 6, 7) for k in (50, 100, 250, 1000)
) + ("DICT_ARUCO_ORIGINAL", "DICT_APRILTAG_16h5", "DICT_APRILTAG_25h9", "DICT_APRILTAG_36h10", "DICT_APRILTAG_36h11")


@dataclass(frozen=True, kw_only=True)
class AprilGridTarget(Model):
    """Kalibr AprilGrid (tag36h11): tag ids row-major from the bottom-left tag."""

    target_type: str = spec_field("target family", choices=("aprilgrid",))
    tagCols: int = spec_field("number of tags across", ge=1, le=100)
    tagRows: int = spec_field("number of tags down", ge=1, le=100)
    tagSize: float = spec_field("edge of one tag's black square", unit="m", gt=0.0, le=2.0)
    tagSpacing: float = spec_field("gap between tags as a fraction of tagSize", gt=0.0, le=2.0)
    tagBorderBits: int = spec_field("black border of each tag in bits (Kalibr prints 2, most tools 1)", default=2,
                                    ge=1, le=4)
    schema_version: int = _version_field()
    notes: str | None = spec_field("free text", default=None)


@dataclass(frozen=True, kw_only=True)
class CheckerboardTarget(Model):
    """Kalibr checkerboard: counts are INNER corners, not squares."""

    target_type: str = spec_field("target family", choices=("checkerboard",))
    targetCols: int = spec_field("inner corners across (squares across minus one)", ge=2, le=200)
    targetRows: int = spec_field("inner corners down (squares down minus one)", ge=2, le=200)
    rowSpacingMeters: float = spec_field("square size along a column", unit="m", gt=0.0, le=2.0)
    colSpacingMeters: float = spec_field("square size along a row", unit="m", gt=0.0, le=2.0)
    schema_version: int = _version_field()
    notes: str | None = spec_field("free text", default=None)

    def check(self):
        if self.targetCols == self.targetRows:
            yield "targetRows", ("equals targetCols: a square grid of corners has no defined orientation; "
                                 "use a board with an odd/even pair of counts")


@dataclass(frozen=True, kw_only=True)
class CharucoTarget(Model):
    """ChArUco board (OpenCV): a checkerboard with ArUco markers in its white squares."""

    target_type: str = spec_field("target family", choices=("charuco",))
    squaresX: int = spec_field("squares across", ge=3, le=200)
    squaresY: int = spec_field("squares down", ge=3, le=200)
    squareSize: float = spec_field("edge of one square", unit="m", gt=0.0, le=2.0)
    markerSize: float = spec_field("edge of one ArUco marker", unit="m", gt=0.0, le=2.0)
    dictionary: str = spec_field("ArUco dictionary", choices=ARUCO_DICTIONARIES)
    legacyPattern: bool = spec_field("OpenCV < 4.6 layout (even row counts start with a marker)", default=False)
    schema_version: int = _version_field()
    notes: str | None = spec_field("free text", default=None)

    def check(self):
        if self.markerSize >= self.squareSize:
            yield "markerSize", f"must be smaller than squareSize ({self.squareSize} m), got {self.markerSize}"


TARGET_TYPES = {"aprilgrid": AprilGridTarget, "checkerboard": CheckerboardTarget, "charuco": CharucoTarget}



def _same(node):
    """A migration that changes nothing but the version: the new version's fields have defaults.

    Version 2 adds fields that have defaults (stock tolerances, the camera's height sigma, the lateral
    limit): a version-1 file means the same with them at their defaults. The version goes up so that an
    older tool refuses a file that uses them with one clear line ("newer than this tool reads").
    Version 3 adds the camera's lateral offset and yaw on its track (mounting) and the stock's body width,
    and line files. Version 4 adds the stock's source kinds (default "typical") and, for trains, moves
    camera.std into camera.covariance (``_train_v3_to_v4``)."""
    return node


# ------------------------------------------------------------------- lines

TURNOUT_MEET_TOL_M = 0.05  # a branch's end lies this close to the point of the track it leaves or joins
TURNOUT_MEET_TOL_DEG = 0.5  # ... and runs parallel to it within this (a switch leaves tangentially)
CROSSING_TOL_DEG = 0.5  # a turnout's 1:N: the branch's heading against the track within this of atan(1/N)
FROG_SEPARATION_M = 1.435  # ... at its crossing, where the centre lines lie a standard gauge apart


@dataclass(frozen=True, kw_only=True)
class GroundPoint(Model):
    """A point in the line's ground frame (docs/conventions.md, "Ground frame")."""

    x_m: float = spec_field("ground frame x", unit="m")
    y_m: float = spec_field("ground frame y (to the left of x)", unit="m")


@dataclass(frozen=True, kw_only=True)
class TrackPiece(Model):
    """One piece of a track's centre line: straight, or a circular arc."""

    length_m: float = spec_field("length along the centre line", unit="m", gt=0.0, le=20000.0)
    radius_m: float | None = spec_field(
        "an arc's radius, positive when it curves to the left (towards increasing heading), negative to the "
        "right; absent: straight", default=None, unit="m")

    def check(self):
        if self.radius_m is not None and abs(self.radius_m) < 50.0:
            yield "radius_m", f"must be at least 50 m either way (tightest metro curves are about 60 m), got {self.radius_m}"

    @property
    def curvature_per_m(self) -> float:
        return 0.0 if self.radius_m is None else 1.0 / self.radius_m


@dataclass(frozen=True, kw_only=True)
class Track(Model):
    """A named track: where its centre line starts, its pieces, and its rail height."""

    track_id: str = _id_field("track name, unique in the line")
    start: GroundPoint = spec_field("the centre line's first point")
    start_heading_deg: float = spec_field(
        "direction of increasing chainage at the start, from ground x towards ground y", unit="deg", abs_lt=360.0)
    start_chainage_m: float = spec_field("chainage at the start", default=0.0, unit="m")
    pieces: tuple[TrackPiece, ...] = spec_field("the centre line's pieces in order of chainage", min_items=1)
    rail_height_m: float = spec_field("height of the rail top above the ground frame's origin at the start",
                                      default=0.0, unit="m", abs_lt=1000.0)
    gradient_permille: float = spec_field("rise of the rail top per 1000 m of chainage (negative: falling)",
                                          default=0.0, abs_lt=80.0)

    def path(self) -> TrackPath:
        """The centre line as geometry (``calib.track_geometry.TrackPath``)."""
        return TrackPath(self.start.x_m, self.start.y_m, float(np.radians(self.start_heading_deg)),
                         self.start_chainage_m, tuple((p.length_m, p.curvature_per_m) for p in self.pieces))

    @property
    def end_chainage_m(self) -> float:
        return self.start_chainage_m + sum(p.length_m for p in self.pieces)

    def rail_height_at(self, chainage_m):
        return self.rail_height_m + (np.asarray(chainage_m, np.float64) - self.start_chainage_m) * self.gradient_permille / 1000.0


@dataclass(frozen=True, kw_only=True)
class Turnout(Model):
    """Where a branch track leaves (or joins) a track: a switch. A crossover is two turnouts, one at each
    end of the branch that joins two tracks."""

    turnout_id: str = _id_field("turnout name, unique in the line")
    track: str = _id_field("the track the branch leaves or joins (a track_id of this line)")
    chainage_m: float = spec_field("the switch's point on that track (where the branch meets it)", unit="m")
    branch: str = _id_field("the branch track (a track_id of this line)")
    branch_end: str = spec_field("which end of the branch meets the track", default="start", choices=("start", "end"))
    ratio_n: float | None = spec_field(
        "the crossing's 1:N (9 for a 1:9 turnout): the branch's heading against the track's, where it is "
        "steepest, is atan(1/N); absent: not checked", default=None, gt=1.0, le=100.0)


@dataclass(frozen=True, kw_only=True)
class Zone(Model):
    """A protected zone: a track interval between fouling points, or a ground polygon."""

    zone_id: str = _id_field("zone name, unique in the line")
    description: str | None = spec_field("free text (what it protects)", default=None)
    track: str | None = spec_field("the zone as an interval of this track (a track_id of this line)", default=None,
                                   pattern=ID_PATTERN, pattern_help=_ID_HELP)
    from_chainage_m: float | None = spec_field("the interval's first fouling point", default=None, unit="m")
    to_chainage_m: float | None = spec_field("the interval's second fouling point", default=None, unit="m")
    half_width_m: float = spec_field(
        "half the zone's width about the track's centre line (the kinematic envelope)", default=1.9, unit="m",
        gt=0.5, le=5.0)
    polygon: tuple[GroundPoint, ...] = spec_field("the zone as a ground polygon (instead of a track interval)",
                                                  default=())

    def check(self):
        interval = self.track is not None or self.from_chainage_m is not None or self.to_chainage_m is not None
        if interval == bool(self.polygon):
            yield "track", "give the zone either as a track interval (track, from_chainage_m, to_chainage_m) or as a polygon"
            return
        if interval:
            for name in ("track", "from_chainage_m", "to_chainage_m"):
                if getattr(self, name) is None:
                    yield name, "required for a zone given as a track interval"
            if self.from_chainage_m is not None and self.to_chainage_m is not None and self.to_chainage_m <= self.from_chainage_m:
                yield "to_chainage_m", f"must exceed from_chainage_m ({self.from_chainage_m} m), got {self.to_chainage_m}"
        elif not polygon_is_simple([(p.x_m, p.y_m) for p in self.polygon]):
            yield "polygon", "must be a simple polygon: at least 3 corners, no crossing or touching edges, an area"

    def ground_polygon(self, paths: dict) -> np.ndarray:
        """The zone as a ground polygon (``(N, 2)``): its own, or its track interval's band of ``half_width_m``
        about the centre line (``paths``: track id -> ``TrackPath``)."""
        if self.polygon:
            return np.array([(p.x_m, p.y_m) for p in self.polygon])
        return band_polygon(paths[self.track], self.from_chainage_m, self.to_chainage_m, self.half_width_m)


@dataclass(frozen=True, kw_only=True)
class FixedOccluder(Model):
    """Something fixed that hides what is behind it from the camera: a pillar, a wall, a building."""

    occluder_id: str = _id_field("occluder name, unique in the line")
    kind: str = spec_field("what it is", default="pillar", choices=("pillar", "wall", "building", "structure"))
    footprint: tuple[GroundPoint, ...] = spec_field("its outline on the ground (a simple polygon)", min_items=3)
    top_m: float = spec_field("its top's height in the ground frame", unit="m", abs_lt=1000.0)

    def check(self):
        if not polygon_is_simple([(p.x_m, p.y_m) for p in self.footprint]):
            yield "footprint", "must be a simple polygon: no crossing or touching edges, an area"


@dataclass(frozen=True, kw_only=True)
class Line(Model):
    """A line's track geometry around its turnouts, in a local ground frame: tracks, turnouts, protected
    zones, fixed occluders."""

    schema_version: int = _version_field()
    line_id: str = _id_field("line id; must match the file name")
    name: str = spec_field("human-readable name")
    ground_frame: str = spec_field(
        "where the ground frame's origin is and where its x points (a survey mark, a track plan's datum)")
    tracks: tuple[Track, ...] = spec_field("the tracks", min_items=1)
    turnouts: tuple[Turnout, ...] = spec_field("switches between the tracks", default=())
    zones: tuple[Zone, ...] = spec_field("protected zones", default=())
    occluders: tuple[FixedOccluder, ...] = spec_field("known fixed occluders", default=())
    source: str | None = spec_field("where the geometry comes from (track plan, survey)", default=None)
    notes: str | None = spec_field("free text", default=None)
    last_write: WriteRecord | None = spec_field("written by the tools", default=None, managed=True)

    def track(self, track_id: str) -> Track:
        for t in self.tracks:
            if t.track_id == track_id:
                return t
        raise KeyError(track_id)

    def joins(self) -> tuple:
        """Each turnout's ``calib.track_geometry.Join``: where a car running off its branch's end runs on."""
        paths = {t.track_id: t.path() for t in self.tracks}
        return tuple(join_at(tu.branch, paths[tu.branch], tu.branch_end, tu.track, paths[tu.track], tu.chainage_m)
                     for tu in self.turnouts)

    def check(self):
        for name, items, key in (("tracks", self.tracks, "track_id"), ("turnouts", self.turnouts, "turnout_id"),
                                 ("zones", self.zones, "zone_id"), ("occluders", self.occluders, "occluder_id")):
            seen = set()
            for i, it in enumerate(items):
                v = getattr(it, key)
                if v in seen:
                    yield f"{name}[{i}].{key}", f"{v!r} is used twice"
                seen.add(v)
        tracks = {t.track_id: t for t in self.tracks}
        known = ", ".join(tracks)
        for i, z in enumerate(self.zones):
            if z.track is None:
                continue
            t = tracks.get(z.track)
            if t is None:
                yield f"zones[{i}].track", f"no track {z.track!r} in this line (tracks: {known})"
                continue
            for name in ("from_chainage_m", "to_chainage_m"):
                v = getattr(z, name)
                if v is not None and not t.start_chainage_m <= v <= t.end_chainage_m:
                    yield f"zones[{i}].{name}", (f"{v} m lies off track {t.track_id!r} (chainage {t.start_chainage_m:g} "
                                                 f"to {t.end_chainage_m:g} m)")
        for i, tu in enumerate(self.turnouts):
            yield from self._turnout_problems(f"turnouts[{i}]", tu, tracks, known)

    @staticmethod
    def _turnout_problems(path: str, tu: Turnout, tracks: dict, known: str):
        for name in ("track", "branch"):
            if getattr(tu, name) not in tracks:
                yield f"{path}.{name}", f"no track {getattr(tu, name)!r} in this line (tracks: {known})"
                return
        if tu.track == tu.branch:
            yield f"{path}.branch", "must be another track than track"
            return
        t, b = tracks[tu.track], tracks[tu.branch]
        if not t.start_chainage_m <= tu.chainage_m <= t.end_chainage_m:
            yield f"{path}.chainage_m", (f"{tu.chainage_m} m lies off track {t.track_id!r} (chainage "
                                         f"{t.start_chainage_m:g} to {t.end_chainage_m:g} m)")
            return
        tx, ty, th = (float(v) for v in t.path().pose(tu.chainage_m))
        bs = b.start_chainage_m if tu.branch_end == "start" else b.end_chainage_m
        bx, by, bh = (float(v) for v in b.path().pose(bs))
        gap = float(np.hypot(bx - tx, by - ty))
        if gap > TURNOUT_MEET_TOL_M:
            yield f"{path}.chainage_m", (f"the branch {b.track_id!r}'s {tu.branch_end} lies {gap:.2f} m from track "
                                         f"{t.track_id!r} at {tu.chainage_m:g} m: the tracks do not meet")
            return
        turn = float(np.degrees(abs(wrap_angle(bh - th))))
        if min(turn, 180.0 - turn) > TURNOUT_MEET_TOL_DEG:
            yield f"{path}.branch", (f"the branch {b.track_id!r} meets track {t.track_id!r} at {min(turn, 180 - turn):.2f} deg: "
                                     f"a switch leaves its track tangentially (within {TURNOUT_MEET_TOL_DEG:g} deg)")
            return
        if tu.ratio_n is not None:
            # the crossing (the frog): where the branch's centre line has left the track's by a gauge; the
            # angle between the two there (the track may curve, the branch may curve on beyond it)
            s = np.linspace(b.start_chainage_m, b.end_chainage_m, 2001)
            if tu.branch_end == "end":
                s = s[::-1]
            x, y, h = b.path().pose(s)
            _, lat, th_at = t.path().nearest(x, y)
            away = np.flatnonzero(np.abs(lat) >= FROG_SEPARATION_M)
            want = float(np.degrees(np.arctan(1.0 / tu.ratio_n)))
            if len(away) == 0:
                yield f"{path}.ratio_n", (f"the branch {b.track_id!r} never leaves track {t.track_id!r} by a gauge "
                                          f"({FROG_SEPARATION_M} m): no crossing to check 1:{tu.ratio_n:g} at")
                return
            k = away[0]
            dev = abs(float(wrap_angle(h[k] - th_at[k])))
            angle = float(np.degrees(min(dev, np.pi - dev)))
            if abs(angle - want) > CROSSING_TOL_DEG:
                yield f"{path}.ratio_n", (f"1:{tu.ratio_n:g} crosses at {want:.2f} deg, but the branch meets track "
                                          f"{t.track_id!r} at {angle:.2f} deg at its crossing (where their centre "
                                          f"lines lie a gauge apart)")


def _std_to_covariance(camera) -> None:
    """A version-3 ``camera`` mapping node's ``std`` block as a version-4 ``covariance`` (uncorrelated)."""
    from calib.config.strict_yaml import Mapping, Scalar, Sequence

    if not isinstance(camera, Mapping) or "std" not in camera.items:
        return
    std = camera.items.pop("std")
    line = camera.key_lines.pop("std", None)
    if not isinstance(std, Mapping):  # std: null (or nothing usable): no uncertainty known
        return
    names, values = [], []
    for k in ("fx", "fy", "cx", "cy"):
        if k in std.items:
            names.append(Scalar(k, True, line))
            values.append(std.items[k])
    dist = std.items.get("dist")
    if isinstance(dist, Sequence):  # thin-prism terms (s1-s4) have no name in a covariance: their sigmas go
        for k, v in zip(INTRINSIC_NAMES[4:], dist.items):
            names.append(Scalar(k, True, line))
            values.append(v)
    camera.items["covariance"] = Mapping({"parameters": Sequence(names, line, True), "std": Sequence(values, line, True)},
                                         {"parameters": line, "std": line}, line)
    camera.key_lines["covariance"] = line


def _train_v3_to_v4(node):
    """Version 4: camera.std (per-parameter sigmas) becomes camera.covariance, uncorrelated as std was
    read; mounting.covariance and the stock's source kinds are new, with defaults."""
    from calib.config.strict_yaml import Mapping, Sequence

    _std_to_covariance(node.items.get("camera"))
    history = node.items.get("history")
    if isinstance(history, Sequence):
        for entry in history.items:
            if isinstance(entry, Mapping):
                _std_to_covariance(entry.items.get("camera"))
    return node


#: ``MIGRATIONS[kind][n]`` turns a version-n mapping node into version n+1
#: (kind: "train", "rolling_stock", "target", "line").
MIGRATIONS: dict[str, dict] = {"train": {1: _same, 2: _same, 3: _train_v3_to_v4},
                               "rolling_stock": {1: _same, 2: _same, 3: _same},
                               "target": {1: _same, 2: _same, 3: _same}, "line": {3: _same}}
