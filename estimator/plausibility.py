"""Is a ranged band a carriage's window band, where one can be? (Pure: numpy and the level frame.)

A band is ranged by assuming it is a stock's window band: its two edge lines
are the windows' upper and lower edges, ``window_height_m`` apart on a
vertical side. What else in a frame looks like a band (a ceiling's light
strip, a lit sign, a platform edge, a building's windows, the sky between two
structures) ranges too, to some distance. Real geometry tells them apart:

- **heights**: at the range found, the edge lines' rays meet heights above the
  rail (the camera's height above the rail minus the range times the ray's
  depression); both must be the stock's window heights, within the stock's
  as-built tolerance plus ``HEIGHT_SIGMAS`` of what the range's sigma, the
  camera's height in service (suspension), the pitch's measured sigma and the
  body's pitch in service allow. A
  ceiling strip lies metres higher, a platform edge lower. Needs the camera's
  height above the rail and the stock's window bottom height;
- **lateral**: the side must lie where a track can be. With the line's geometry
  and the camera's place on it (``TrackSides``): beside one of the line's
  tracks, half the stock's body width from its centre line on the side facing
  the camera, within ``LINE_SIGMAS`` of what the range's sigma, the camera's
  lateral offset and yaw sigmas and a body's sway on its track allow (a band
  beyond every modelled track's ends is judged as without a line). Without a
  line: no farther left or right of the camera than the train config's
  ``max_lateral_offset_m`` plus, at depth Z, Z times the tangent of its
  ``max_track_heading_deg`` (a track diverging from ours ahead);
- **length**: a band seen whole (neither end at the image border or behind an
  occluder it shows) spans, from its first window's outer edge to its last's,
  between ``CAR_SHARE_MIN`` of a car's band (a pillar beside its end may hide
  some) and ``CAR_LENGTH_TOL`` more than it, give or take the range's and
  the heading's errors: a lit sign or panel at window height is a few metres
  long, whatever its distance;
- **windows**: where the band's windows are resolved, their width and pitch
  must be the stock's within its tolerances plus ``LAYOUT_SIGMAS`` of the
  measurement's (a window's ends are found to about a column; the range's
  sigma scales every length), and one car shows no more windows than the stock
  has (one more: a window split by a passenger). Resolved: a window and the gap between two span ``RESOLVED_PX``
  columns each at the band's far end (below that, blur joins neighbouring
  windows' runs); the width is judged on any run (a lit strip without gaps
  is one run, as wide as itself), the spacing over at least ``MIN_RUNS`` runs,
  and then their ratio, which neither the range nor the side's heading
  scales (lengths along a side seen at a grazing angle are uncertain by
  ``HEADING_SIGMA_RAD`` times the cotangent of the angle);
- **range**: a range beyond ``MAX_RANGE_M`` or with a sigma over
  ``MAX_REL_SIGMA`` of itself comes from edges that are not a band's.

``rejection`` returns the first check a band fails, as ``(check, reason)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from calib.level import depression_tan, rays_level
from calib.track_geometry import CameraOnTrack, TrackPath
from estimator.bandgeometry import Calibration
from estimator.stock import StockCandidate

__all__ = ["CHECKS", "MAX_RANGE_M", "MAX_REL_SIGMA", "Limits", "TrackFeet", "TrackSides", "edge_heights_above_rail_m",
           "ground_rays", "ground_rays_of", "height_rejection", "rejection", "scaled_detection", "track_feet", "windows_seen"]

CHECKS = ("range", "lateral", "height", "length", "windows")
MAX_RANGE_M = 250.0  # past this, a band is a few pixels: no range is reported
MAX_REL_SIGMA = 0.2  # a range less certain than this is no range
HEIGHT_SIGMAS = 4.0
HEIGHT_COLUMNS = 24  # the height check's medians are taken over this many of a band's columns at most
LINE_SIGMAS = 4.0
BODY_SWAY_M = 0.05  # a body's lateral play about its track's centre line (wheelsets, wear, suspension), one sigma
ANY_BODY_HALF_WIDTH_M = (1.2, 1.7)  # a stock without body_width_m: any metro body's, 2.4 to 3.4 m wide
END_MARGIN_M = 0.01  # a foot this near a track's end may be one clamped there: beyond the track
LAYOUT_SIGMAS = 4.0
WINDOW_END_PX = 1.0  # where a window's run of columns begins or ends, one sigma, in columns
RESOLVED_PX = 6.0  # windows are resolved where a window and the gap between two span this many columns each
HEADING_SIGMA_RAD = float(np.radians(2.0))  # the side line's heading, one sigma, for lengths along a band
CAR_SHARE_MIN = 0.4  # a band seen whole spans at least this share of a car's band (a pillar may hide its end)
CAR_LENGTH_TOL = 0.15  # ... and at most this much more than it (a longer one is cut between cars before)
COUNT_TOL = 1  # a whole car may show one run more than its windows (a window split by a passenger, a mullion)
MIN_RUNS = 4  # ... and the band shows this many runs of window columns (three spacings) to measure them by
SEED_REL_SIGMA = 0.05  # the range's relative sigma where the method gives none (the seed's)


@dataclass(frozen=True)
class TrackSides:
    """The line's tracks seen from the camera: where a target's side can lie (the lateral check with a line).

    ``tracks``: ``(track_id, centre line)``; ``camera``: the optical centre's place and heading in the
    line's ground frame; the sigmas: the mounting's lateral offset and yaw; ``occluders``: what may hide a
    band's end (tracking: an end beside one is not its car's); ``joins``: where a track ends on another
    (``calib.track_geometry.Join``: a tracked car running off a branch's end runs on along the track it joins).
    """

    camera: CameraOnTrack
    tracks: tuple[tuple[str, TrackPath], ...]
    lateral_std_m: float = 0.03
    yaw_std_rad: float = float(np.radians(0.2))
    along_std_m: float = 0.0  # the camera's place along its track (odometry's chainage sigma; 0: standing at --at)
    occluders: tuple = ()  # the line's fixed occluders' ground footprints, each ``((x_m, y_m), ...)``
    joins: tuple = ()  # the line's turnouts as ``Join``s


@dataclass(frozen=True)
class Limits:
    """What the train config (and the line, when given) knows of where a target's band can be."""

    camera_height_above_rail_m: float | None = None  # mounting.height_above_rail_m
    camera_height_std_m: float = 0.05  # mounting.height_above_rail_std_m
    max_lateral_offset_m: float = 8.0  # the train config's max_lateral_offset_m
    pitch_in_service_std_rad: float = float(np.radians(0.1))  # mounting.pitch_in_service_std_deg
    max_track_heading_rad: float = float(np.radians(8.0))  # the train config's max_track_heading_deg
    line: TrackSides | None = None  # the line's tracks and the camera's place among them

    def height_check_missing(self, stocks) -> str | None:
        """Why the height check cannot run (what is not configured), or None when it can."""
        if self.camera_height_above_rail_m is None:
            return "mounting.height_above_rail_m is not set"
        missing = [s.stock_id for s in stocks if s.window_bottom_above_rail_m is None]
        if missing:
            return f"window_bottom_above_rail_m is not set for {', '.join(missing)}"
        return None


def edge_heights_above_rail_m(cal: Calibration, u: np.ndarray, v: np.ndarray, range_m: np.ndarray,
                              camera_height_m: float) -> np.ndarray:
    """Height above the rail where the rays through pixels ``(u, v)`` reach horizontal range ``range_m``."""
    rays = rays_level(cal.camera, np.stack([u, v], -1), cal.pitch_rad, cal.roll_rad)
    return camera_height_m - np.asarray(range_m) * depression_tan(rays)


def windows_seen(runs: int, width_m: float | None, pitch_m: float | None, count: int | None,
                 length_m: float | None = None) -> dict:
    """The detection's ``windows`` object: what of its windows the band shows (absent: not measurable).

    ``runs``: runs of window columns along the band; ``count``: windows of a band seen whole;
    ``length_m``: a band seen whole, from its first window's outer edge to its last's.
    """
    out = {"runs": runs, "width_m": width_m, "pitch_m": pitch_m, "count": count, "length_m": length_m}
    return {k: (round(v, 3) if isinstance(v, float) else v) for k, v in out.items() if v is not None}


GROUND_SAMPLES = 32  # a band's samples taken to the ground frame (the line's checks, tracking): its medians and ends


def _columns(det: dict, key: str) -> np.ndarray:
    return np.array([s[key] for s in det["samples"]], np.float64)


def _range_check(det: dict):
    rel = det.get("range_sigma_m", 0.0) / max(det["range_m"], 1e-9)
    if det["range_m"] > MAX_RANGE_M or rel > MAX_REL_SIGMA:
        return "range", (f"range {det['range_m']:.1f} m with sigma {det.get('range_sigma_m', float('nan')):.1f} m "
                         f"is not plausible")
    return None


@dataclass(frozen=True)
class TrackFeet:
    """Ground points beside one track: their feet on its centre line and how far each misses where a body's
    side lies (``track_feet``)."""

    chainage_m: np.ndarray
    lateral_m: np.ndarray  # positive left of increasing chainage
    heading_rad: np.ndarray
    on: np.ndarray  # the feet inside the track (not clamped to an end)
    miss_m: np.ndarray  # from the side facing the camera of a body ``lo``-``hi`` half wide


def track_feet(path: TrackPath, camera: CameraOnTrack, gx, gy, lo: float, hi: float) -> TrackFeet | None:
    """Ground points ``(gx, gy)`` measured from ``path``: None when no foot lies inside the track (within
    ``END_MARGIN_M`` of its ends counts as beyond). The side facing the camera is taken at each point: the
    camera's side of the centre line there (on a curve it changes along a band), or, where the camera stands
    within the body's half width of it (its own track), the side the point is on."""
    s, lat, h, fx, fy = path.feet(gx, gy)
    on = (s > path.chainage0_m + END_MARGIN_M) & (s < path.chainage_end_m - END_MARGIN_M)
    if not np.any(on):
        return None
    cam_lat = -(camera.x_m - fx) * np.sin(h) + (camera.y_m - fy) * np.cos(h)
    sign = np.where(np.abs(cam_lat) >= lo, np.sign(cam_lat), np.sign(lat))
    off = sign * lat  # > 0: on the camera's side of the centre line
    miss = np.maximum(lo - off, 0.0) + np.maximum(off - hi, 0.0)
    return TrackFeet(s, lat, h, on, miss)


def ground_rays(det: dict, sides: TrackSides, max_points: int = GROUND_SAMPLES):
    """A detection's samples in the line's ground frame: ``(gx, gy, ray, r, range_sigma)``, the points, the
    unit rays from the camera to them (``(n, 2)``), their distances and their ranges' sigmas; at most
    ``max_points`` of them, evenly spread over the band, its first and last sample kept (its ends)."""
    return tuple(a[0] for a in ground_rays_of([det], sides, max_points)[:5])


def ground_rays_of(dets: list[dict], sides: TrackSides, max_points: int = GROUND_SAMPLES):
    """``ground_rays`` of several detections at once, a row each, padded to the longest with the row's first
    sample: ``(gx, gy, ray, r, range_sigma, u, valid)``, each ``(bands, n)`` (``ray``: ``(bands, n, 2)``), ``u``
    the samples' image columns (NaN where a sample has none), ``valid`` the samples that are the band's own."""
    rows = []
    for det in dets:
        samples = det["samples"]
        m = len(samples)
        if m > max_points:  # evenly spread, both ends kept
            samples = [samples[round(i * (m - 1) / (max_points - 1))] for i in range(max_points)]
        rows.append(samples)
    n = max(len(row) for row in rows)
    flat = [s for row in rows for s in row + [row[0]] * (n - len(row))]
    x, z, rs, u = np.array([(s["x_m"], s["z_m"], s["range_sigma_m"] if "range_sigma_m" in s else SEED_REL_SIGMA * s["range_m"],
                             s.get("u", np.nan)) for s in flat], np.float64).reshape(len(rows), n, 4).transpose(2, 0, 1)
    gx, gy = sides.camera.to_ground(x, z)
    ray = np.stack([gx - sides.camera.x_m, gy - sides.camera.y_m], -1)
    r = np.maximum(np.hypot(ray[..., 0], ray[..., 1]), 1e-9)
    valid = np.arange(n)[None, :] < np.array([len(row) for row in rows])[:, None]
    return gx, gy, ray / r[..., None], r, rs, u, valid


def _line_check(det: dict, sides: TrackSides, stock: StockCandidate):
    """``(judged, why)``: the lateral check against the line's tracks (not judged: the band lies beyond
    every track's ends)."""
    gx, gy, ray, r, rs = ground_rays(det, sides)
    if stock.body_width_m is not None:
        lo = hi = stock.body_width_m / 2
    else:
        lo, hi = ANY_BODY_HALF_WIDTH_M
    best, judged = None, False
    for track_id, path in sides.tracks:
        feet = track_feet(path, sides.camera, gx, gy, lo, hi)
        if feet is None:
            continue
        judged = True
        on, h, miss = feet.on, feet.heading_rad[feet.on], feet.miss_m[feet.on]
        normal = np.stack([-np.sin(h), np.cos(h)], -1)
        across = np.abs(np.sum(ray[on] * normal, axis=1))  # a range error moves the point along its ray
        along = np.sqrt(np.maximum(1.0 - across**2, 0.0))  # a yaw error moves it across its ray
        sigma = np.sqrt((rs[on] * across) ** 2 + sides.lateral_std_m**2 + (sides.yaw_std_rad * r[on] * along) ** 2
                        + BODY_SWAY_M**2)
        m, sg = float(np.median(miss)), float(np.median(sigma))
        if m <= LINE_SIGMAS * sg:
            return True, None
        if best is None or m - LINE_SIGMAS * sg < best[0]:
            width = f"{2 * lo:.2f} m" if lo == hi else f"{2 * lo:.1f} to {2 * hi:.1f} m"
            best = (m - LINE_SIGMAS * sg, f"its side lies {m:.2f} m from where a body {width} wide on track "
                                          f"{track_id!r} (the nearest) has its side (allowed {LINE_SIGMAS * sg:.2f} m)")
    if not judged:
        return False, None
    return True, ("lateral", best[1])


def _lateral_check(det: dict, limits: Limits, stock: StockCandidate):
    if limits.line is not None:
        judged, why = _line_check(det, limits.line, stock)
        if judged:
            return why
    x = float(np.median(_columns(det, "x_m")))
    z = float(np.median(_columns(det, "z_m")))
    # a track beside ours, or one diverging from it (at most max_track_heading from our heading) ahead
    allowed = limits.max_lateral_offset_m + max(z, 0.0) * float(np.tan(limits.max_track_heading_rad))
    if abs(x) > allowed:
        side = "right" if x > 0 else "left"
        return "lateral", (f"its side lies {abs(x):.1f} m to the {side} at {z:.0f} m, beyond where a track can be "
                           f"({allowed:.1f} m: max_lateral_offset_m {limits.max_lateral_offset_m:g} m and "
                           f"max_track_heading_deg {np.degrees(limits.max_track_heading_rad):g})")
    return None


def _rel_sigma(det: dict) -> float:
    sig = det.get("range_sigma_m")
    return SEED_REL_SIGMA if sig is None else sig / max(det["range_m"], 1e-9)


def _height_check(det: dict, stock: StockCandidate, cal: Calibration, limits: Limits):
    return height_rejection(_columns(det, "u"), _columns(det, "v_top"), _columns(det, "v_bottom"),
                            _columns(det, "range_m"), _rel_sigma(det), stock, cal, limits)


def height_rejection(u, v_top, v_bottom, range_m, rel_sigma: float, stock: StockCandidate, cal: Calibration,
                     limits: Limits) -> tuple[str, str] | None:
    """The height check on a band's columns (``u``, edge rows, ranges; the range's relative sigma): also a
    first look before the corner model (``estimator.pipeline``). None when it passes or cannot run."""
    cam_h, bottom = limits.camera_height_above_rail_m, stock.window_bottom_above_rail_m
    if cam_h is None or bottom is None:
        return None
    rng = np.asarray(range_m, np.float64)
    # medians over the band's columns: HEIGHT_COLUMNS of them, evenly spread, tell the same (and a ray costs an
    # undistortion each)
    sub = np.unique(np.linspace(0, len(rng) - 1, min(len(rng), HEIGHT_COLUMNS)).astype(int))
    u, v_top, v_bottom, rng = (np.asarray(a, np.float64)[sub] for a in (u, v_top, v_bottom, rng))
    rel = rel_sigma
    worst = None
    n = len(u)
    both = edge_heights_above_rail_m(cal, np.r_[u, u], np.r_[v_bottom, v_top], np.r_[rng, rng], cam_h)  # one undistortion
    for h, key, nominal, tol in ((both[:n], "v_bottom", bottom, stock.window_bottom_above_rail_tol_m),
                                 (both[n:], "v_top", bottom + stock.window_height_m,
                                  stock.window_bottom_above_rail_tol_m + stock.window_height_tol_m)):
        r, below = float(np.median(rng)), float(np.median(cam_h - h))  # range, and how far the edge lies below the camera
        # the range's sigma moves the edge's depth below the camera with it; the pitch's sigmas (the
        # measurement's, and the body's on its suspension in service) tilt the ray
        pitch = np.hypot(cal.sigma("pitch"), limits.pitch_in_service_std_rad)
        sigma = float(np.sqrt((below * rel) ** 2 + limits.camera_height_std_m**2 + (r * pitch) ** 2))
        off = float(np.median(h)) - nominal
        allowed = tol + HEIGHT_SIGMAS * sigma
        if abs(off) > allowed and (worst is None or abs(off) - allowed > worst[0]):
            edge = "lower" if key == "v_bottom" else "upper"
            worst = (abs(off) - allowed, f"its {edge} edge lies {float(np.median(h)):.2f} m above the rail, "
                                         f"{abs(off):.2f} m {'above' if off > 0 else 'below'} the stock's "
                                         f"{nominal:.2f} m (allowed {allowed:.2f} m)")
    return None if worst is None else ("height", worst[1])


def _m_per_column(det: dict) -> float:
    """Metres along the side per image column at the band's far end (the most over its samples)."""
    p = np.stack([_columns(det, "x_m"), _columns(det, "z_m")], -1)
    du = np.diff(_columns(det, "u"))
    if len(du) == 0:
        return np.inf
    return float(np.max(np.linalg.norm(np.diff(p, axis=0), axis=1) / np.maximum(np.abs(du), 1e-9)))


def _length_check(det: dict, stock: StockCandidate):
    length = (det.get("windows") or {}).get("length_m")
    if length is None or stock.band_length_m is None:
        return None
    nominal = stock.band_length_m
    slack = nominal * float(np.hypot(_rel_sigma(det), _grazing_rel(det))) * LAYOUT_SIGMAS
    lo, hi = CAR_SHARE_MIN * nominal - slack, (1.0 + CAR_LENGTH_TOL) * nominal + slack
    if not lo <= length <= hi:
        return "length", (f"seen whole, its windows span {length:.1f} m; one car's span {nominal:.1f} m "
                          f"(allowed {max(lo, 0.0):.1f}-{hi:.1f} m)")
    return None


def _grazing_rel(det: dict) -> float:
    """Relative error of lengths along the band from its side line's heading (``HEADING_SIGMA_RAD``).

    A length along the side between two rays is inversely proportional to the sine of the angle theta
    between the rays and the side: a heading off by delta scales it by about 1 - delta cot(theta), much
    where the side is seen at a grazing angle.
    """
    sl = det.get("side_line")
    if not sl:
        return 0.0
    h = np.radians(sl["heading_deg"])
    side = np.array([np.sin(h), np.cos(h)])
    p = np.stack([_columns(det, "x_m"), _columns(det, "z_m")], -1)
    ray = p / np.maximum(np.linalg.norm(p, axis=1, keepdims=True), 1e-9)
    sin_t = float(np.clip(np.min(np.abs(ray[:, 0] * side[1] - ray[:, 1] * side[0])), 1e-3, 1.0))
    return HEADING_SIGMA_RAD * np.sqrt(1.0 - sin_t**2) / sin_t


def _windows_check(det: dict, stock: StockCandidate):
    seen = det.get("windows") or {}
    if seen.get("count") is not None and seen["count"] > stock.windows_per_car + COUNT_TOL:
        return "windows", f"{seen['count']} windows in one car; the stock has {stock.windows_per_car}"
    if stock.window_width_m is None or stock.window_pitch_m is None:
        return None
    m_px = _m_per_column(det)
    if min(stock.window_width_m, stock.window_pitch_m - stock.window_width_m) < RESOLVED_PX * m_px:
        return None  # the windows blur into each other: their runs of columns are not theirs
    rel = float(np.hypot(_rel_sigma(det), _grazing_rel(det)))  # every length along the band scales with these
    end = np.sqrt(2.0) * WINDOW_END_PX * m_px  # a run's two ends
    width, pitch = seen.get("width_m"), seen.get("pitch_m") if seen.get("runs", 0) >= MIN_RUNS else None
    # a window's width from any run (one lit strip with no gaps is one run, as wide as itself); the spacing from
    # at least MIN_RUNS runs (a median of two or three spacings is one gap's chance)
    for value, nominal, tol, name in ((width, stock.window_width_m, stock.window_width_tol_m, "width"),
                                      (pitch, stock.window_pitch_m, stock.window_pitch_tol_m, "pitch")):
        if value is None:
            continue
        allowed = tol + LAYOUT_SIGMAS * float(np.hypot(end, rel * nominal))
        if abs(value - nominal) > allowed:
            return "windows", f"window {name} {value:.2f} m, the stock's {nominal:.2f} m (allowed {allowed:.2f} m)"
    if width is not None and pitch is not None:  # their ratio: what neither the range nor the heading scales
        nominal = stock.window_width_m / stock.window_pitch_m
        tol = nominal * (stock.window_width_tol_m / stock.window_width_m + stock.window_pitch_tol_m / stock.window_pitch_m)
        allowed = tol + LAYOUT_SIGMAS * nominal * float(np.hypot(end / width, end / pitch))
        if abs(width / pitch - nominal) > allowed:
            return "windows", (f"windows {width / pitch:.2f} of their spacing wide, the stock's {nominal:.2f} "
                               f"(allowed {allowed:.2f})")
    return None


def scaled_detection(det: dict, factor: float) -> dict:
    """The detection as another stock would range it: every range and length along it times ``factor``
    (the ratio of the window heights)."""
    out = dict(det, range_m=det["range_m"] * factor,
               samples=[{**s, **{k: s[k] * factor for k in ("range_m", "range_sigma_m", "x_m", "z_m") if k in s}}
                        for s in det["samples"]])
    if "range_sigma_m" in det:
        out["range_sigma_m"] = det["range_sigma_m"] * factor
    if det.get("windows"):
        out["windows"] = {k: (v * factor if k.endswith("_m") else v) for k, v in det["windows"].items()}
    if det.get("side_line"):
        out["side_line"] = {**det["side_line"], "x_m": det["side_line"]["x_m"] * factor,
                            "z_m": det["side_line"]["z_m"] * factor}
    return out


def rejection(det: dict, stock: StockCandidate, cal: Calibration, limits: Limits) -> tuple[str, str] | None:
    """``(check, reason)`` of the first check (``CHECKS``) the detection fails, or None when it passes them all."""
    return (_range_check(det) or _lateral_check(det, limits, stock) or _height_check(det, stock, cal, limits)
            or _length_check(det, stock) or _windows_check(det, stock))
