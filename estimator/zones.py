"""Protected zones: occupied, clear or unknown, each frame (pure: numpy and scipy; issue 18, item 5).

Stage: tracks -> **zone decisions**. A zone (the line's ``zones``: a track interval between
fouling points, or a ground polygon) is

- ``occupied`` when a confirmed carriage track's body footprint lies in it with probability
  at least ``occupied_probability`` (the footprint: the car's length along its line track,
  its body's width across; the probability from the track's chainage sigma and which line
  track it is on), with its evidence: the track, the nearest end's distance to the zone and
  its sigma, the closing speed and the time to reach it;
- ``clear`` only when no train may be in it (every track's probability under
  ``clear_max_probability``, tentative tracks included) and the camera can see all of it:
  the camera's place is known; every point where a train in the zone would show its side
  (the zone's tracks, sampled, at the stock's window heights, on the side facing the
  camera) lies in the image, within the ranging reach (its band at least
  ``min_band_height_px`` tall), is seen at least ``min_side_view_deg`` off the track's
  direction (a train seen end on shows no side: a zone on the camera's own track ahead
  cannot be cleared by its side), and is hidden by no fixed occluder and no nearer train;
  the frame is usable (no glare) and fresh, and its light is a condition the segmenter is
  shown to handle (its model card's ``conditions``);
- ``unknown`` otherwise, with the reason.

Fail safe over time: a zone turns ``occupied`` or ``unknown`` at once, and ``clear`` only
after ``clear_frames`` frames in a row that would each be clear (no flicker). A track lost
while in a zone keeps it ``occupied`` ("lost inside") until the zone has been seen clear for
``lost_clear_s`` (a train does not vanish, and what shows it left is the zone seen empty), or
until it has surely left: moved on with the cars of its train still tracked (confirmed tracks
on its line track, on its side line, within a train's span), or, with none, by its own motion
carried on with its growing sigma. In a zone the camera can never clear, a car lost inside may be
seen again (``_reacquired``: a confirmed track started within ``REACQUIRE_S`` of the loss, on its line
track at its side or on a track a switch joins to it, its chainage and speed within the tracker's gate
of the prediction): it then holds the zone ``unknown``, no longer ``occupied``, until it has left as
above (such a zone is never seen clear from a standing camera: there its prediction's growing sigma
takes it out).

What is static for a standing camera (which points the camera sees, which are behind fixed
occluders) is computed once (``ZoneView``); each frame adds the trains.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from statistics import NormalDist

import numpy as np

from calib.level import project_level_points
from calib.track_geometry import band_polygon, body_in_polygon, point_in_polygon, segments_cross
from estimator.bandgeometry import Calibration
from estimator.plausibility import TrackSides
from estimator.tracking import TRAIN_SPAN_M, TrackerSettings, on_one_side_line, predicted, run_on, snapshot

__all__ = ["ZoneSpec", "ZoneSettings", "ZoneView", "ZoneDecider"]

STATES = ("occupied", "clear", "unknown")
REACQUIRE_S = 5.0  # a car lost inside a zone the camera can never clear may be seen again within this of its loss
MOVE_M, MOVE_RAD = 0.05, 1e-4  # a camera train that moved less than this still sees its zones as it did


@dataclass(frozen=True)
class ZoneSpec:
    """A protected zone as a ground polygon (``(N, 2)``); an interval zone's polygon is ``calib.track_geometry.band_polygon``'s."""

    zone_id: str
    polygon: np.ndarray


@dataclass(frozen=True)
class ZoneSettings:
    """How zones are decided (docs/estimator.md, "Zones")."""

    occupied_probability: float = 0.5  # a confirmed track in the zone with this probability: occupied
    clear_max_probability: float = 0.01  # clear only when every track is in the zone with less
    clear_frames: int = 3  # frames in a row that would be clear before the zone is
    lost_clear_s: float = 2.0  # a track lost inside: held (occupied, or unknown when it may have been seen again)
    # until the zone has been seen clear this long ...
    # ... or until its motion, carried on from when it was lost (its sigma growing), has taken it out
    end_margin_m: float = 1.0  # a car's footprint this much longer at each end (couplers; its centre's placing)
    min_band_height_px: float = 12.0  # the ranging reach: a band at least this tall in the image
    min_side_view_deg: float = 1.0  # a side seen closer than this to end on is not seen
    sample_step_m: float = 1.0  # the zone's tracks sampled this often
    max_age_s: float = 0.5  # a frame older than this (capture to decision) is not fresh
    # a tentative track seen as often as a confirmation takes (bands that place no car) is held as lost inside too
    hold_hits: int = TrackerSettings.confirm_hits


def _intervals(inside: np.ndarray, s: np.ndarray) -> list[tuple[float, float]]:
    """The chainage intervals of the runs of ``inside`` along the samples ``s``."""
    out = []
    idx = np.flatnonzero(np.diff(np.concatenate([[0], inside.astype(np.int8), [0]])))
    for a, b in zip(idx[::2], idx[1::2]):
        out.append((float(s[a]), float(s[b - 1])))
    return out


def _segment_crosses_polygon(p0, p1, poly: np.ndarray) -> np.ndarray:
    """For segments from ``p0`` (2,) to each of ``p1`` (N, 2): whether each crosses (or ends in) the polygon."""
    p1 = np.asarray(p1, np.float64)
    return point_in_polygon(p1[:, 0], p1[:, 1], poly) | segments_cross(p0, p1, poly)


@dataclass
class ZoneView:
    """What the standing camera can see of one zone, and where each line track runs through it.

    ``intervals``: per line track, the chainage intervals where a body on it (its centre line and both
    sides, ``body_half_width_m`` off) overlaps the zone; ``points``: the ground points (N, 2) where a train
    in the zone shows its side to the camera, with ``static_reason`` the first reason any is unseen
    (None: all are seen, fixed occluders included).
    """

    spec: ZoneSpec
    intervals: dict
    points: np.ndarray
    static_reason: str | None

    @staticmethod
    def track_intervals(spec: ZoneSpec, tracks, body_half_width_m: float,
                        settings: ZoneSettings = ZoneSettings()) -> dict:
        """Per line track (``(track_id, path)``), the chainage intervals where a body on it overlaps the zone
        (where the camera stands does not change them: a moving camera's views reuse them)."""
        out = {}
        for tid, path in tracks:
            s = np.arange(path.chainage0_m, path.chainage_end_m + 1e-9, min(settings.sample_step_m, 0.5))
            inside = body_in_polygon(path, s, body_half_width_m, spec.polygon)
            if inside.any():
                out[tid] = _intervals(inside, s)
        return out

    @classmethod
    def build(cls, spec: ZoneSpec, sides: TrackSides | None, cal: Calibration, camera_height_m: float | None,
              window_bottom_m: float | None, window_height_m: float, body_half_width_m: float,
              occluders: tuple = (), settings: ZoneSettings = ZoneSettings(), intervals: dict | None = None) -> ZoneView:
        """``occluders``: ``(occluder_id, footprint (M, 2), top_m)`` of the line's fixed occluders; ``intervals``:
        ``track_intervals``' (computed here when not given)."""
        points, facing = [], []
        if sides is not None:
            if intervals is None:
                intervals = cls.track_intervals(spec, sides.tracks, body_half_width_m, settings)
            paths = dict(sides.tracks)
            for tid, spans in intervals.items():
                path = paths[tid]
                for a, b in spans:
                    ss = np.linspace(a, b, max(int(np.ceil((b - a) / settings.sample_step_m)) + 1, 2))
                    px, py, ph = path.pose(ss)
                    # the body's side facing the camera: the left one when the camera is to the track's left
                    cam_left = (-(sides.camera.x_m - px) * np.sin(ph) + (sides.camera.y_m - py) * np.cos(ph)) > 0
                    off = np.where(cam_left, body_half_width_m, -body_half_width_m)
                    points.append(np.stack([px - off * np.sin(ph), py + off * np.cos(ph)], axis=1))
                    facing.append(ph)
        pts = np.concatenate(points) if points else np.zeros((0, 2))
        heads = np.concatenate(facing) if facing else np.zeros(0)
        view = cls(spec, intervals or {}, pts, None)
        view.static_reason = view._static_reason(sides, cal, camera_height_m, window_bottom_m, window_height_m, heads,
                                                 occluders, settings)
        return view

    def _static_reason(self, sides, cal, camera_height_m, bottom_m, height_m, heads, occluders, settings) -> str | None:
        if sides is None:
            return "the camera's place on the line is not known"
        if not self.intervals:
            return "no track of the line runs through the zone"
        if camera_height_m is None:
            return "mounting.height_above_rail_m is not set: what the camera sees of the zone is unknown"
        if bottom_m is None:
            return "the stock's window_bottom_above_rail_m is not set: what the camera sees of the zone is unknown"
        n = len(self.points)
        X, Z = sides.camera.to_level(self.points[:, 0], self.points[:, 1])
        W, H = cal.camera.image_size_px
        edges = []
        for above in (bottom_m, bottom_m + height_m):
            p = np.stack([X, np.full(n, camera_height_m - above), Z], axis=1)
            edges.append(project_level_points(cal.camera, p, cal.pitch_rad, cal.roll_rad))
        q_bot, q_top = edges
        ahead = Z > 0
        in_view = ahead & np.all(np.isfinite(q_bot) & np.isfinite(q_top), axis=1)
        with np.errstate(invalid="ignore"):
            in_view &= (q_bot[:, 0] >= 0) & (q_bot[:, 0] <= W - 1) & (q_top[:, 0] >= 0) & (q_top[:, 0] <= W - 1)
            in_view &= (q_top[:, 1] >= 0) & (q_bot[:, 1] <= H - 1)
        if not in_view.all():
            return f"{n - in_view.sum()} of its {n} points out of the camera's view"
        tall = q_bot[:, 1] - q_top[:, 1]
        if np.any(tall < settings.min_band_height_px):
            far = float(np.max(np.hypot(X, Z)[tall < settings.min_band_height_px]))
            return (f"beyond the ranging reach: a band {far:.0f} m away is under {settings.min_band_height_px:g} px "
                    "tall")
        # the angle between the ray and the track at each point (a side seen end on is not seen)
        ray = np.arctan2(self.points[:, 1] - sides.camera.y_m, self.points[:, 0] - sides.camera.x_m)
        off_axis = np.abs(np.sin(ray - heads))
        if np.any(off_axis < np.sin(np.radians(settings.min_side_view_deg))):
            return (f"part of it is seen end on (under {settings.min_side_view_deg:g} deg off the track): a train there "
                    "shows no side")
        cam = np.array([sides.camera.x_m, sides.camera.y_m])
        for oid, footprint, top_m in occluders:
            if top_m >= bottom_m and np.any(_segment_crosses_polygon(cam, self.points, np.asarray(footprint))):
                return f"part of it is hidden by the fixed occluder {oid}"
        return None

    def occupancy(self, tracks, paths: dict, car_length_m: float, cache: dict | None = None) -> list[tuple[object, float, dict]]:
        """``(track, probability, evidence)`` of each carriage track on a line track through the zone.

        ``cache``: a dict kept over one frame's zones (each track's line track probabilities and ground point)."""
        out = []
        for t in tracks:
            key = (t.track_id, float(t.x[0]))
            if cache is not None and key in cache:
                probs, sx, sy = cache[key]
            else:
                probs = t.line_track_probabilities() or {t.line_track: 1.0}
                sx, sy, _ = paths[t.line_track].pose(float(t.x[0]))
                if cache is not None:
                    cache[key] = probs, sx, sy
            sigma = math.sqrt(t.chainage_var())
            total, best = 0.0, None
            for tid, p_track in probs.items():
                if tid not in self.intervals or p_track <= 0:
                    continue
                if tid == t.line_track:
                    mu = float(t.x[0])
                elif cache is not None and (key, tid) in cache:
                    mu = cache[key, tid]
                else:
                    mu = _chainage_on(paths[tid], sx, sy)
                    if cache is not None:
                        cache[key, tid] = mu
                half = car_length_m / 2
                p_in = min(sum(_ndtr((b + half - mu) / sigma) - _ndtr((a - half - mu) / sigma)
                               for a, b in self.intervals[tid]), 1.0)
                total += p_track * p_in
                if best is None or p_track * p_in > best[0]:
                    best = (p_track * p_in, tid, mu, half)
            if best is not None:  # the evidence of the line track that puts it in the zone most
                _, tid, mu, half = best
                ev = {"line_track": tid, **_evidence(mu, sigma, float(t.x[1]), half, self.intervals[tid])}
                out.append((t, min(total, 1.0), ev))
        return out

    def hidden_by(self, tracks, paths: dict, car_length_m: float, body_half_width_m: float, cam,
                  cache: dict | None = None, spread_sigmas: float = 0.0) -> int | None:
        """The id of a train whose footprint hides part of the zone from the camera, or None (a footprint wholly
        beside the zone's bearings from the camera, or beyond its farthest point, is passed over: first by the
        circle about its centre that holds it, ``_circle_may_hide``, then by its polygon, ``_may_hide``).
        The footprint runs ``spread_sigmas`` of the track's chainage sigma further at each end (wherever the car
        may be, it may hide what lies behind it). ``cache``: this frame's footprint polygons by track, shared by
        the zones."""
        sector = self._sector(float(cam[0]), float(cam[1]))
        cache = {} if cache is None else cache
        for t in tracks:
            path = paths[t.line_track]
            s = float(t.x[0])
            half = car_length_m / 2 + spread_sigmas * math.sqrt(t.chainage_var())
            if sector is not None:
                x, y, _ = path.pose(s)  # (every point of the footprint within half its length along the track of
                reach = half + body_half_width_m  # its centre, and its half width across: in reach)
                if not _circle_may_hide(sector, float(x), float(y), reach, cam):
                    continue
            key = ("foot", t.track_id)
            if key not in cache:
                cache[key] = band_polygon(path, s - half, s + half, body_half_width_m, 2.0)
            foot = cache[key]
            if sector is not None and not _may_hide(sector, foot, cam):
                continue
            inside = point_in_polygon(self.points[:, 0], self.points[:, 1], foot)
            crosses = segments_cross(cam, self.points, foot) & ~inside
            if crosses.any():
                return t.track_id
        return None

    def _sector(self, cx: float, cy: float):
        """The zone's points seen from ``(cx, cy)``: ``(reference bearing, least and greatest bearing about it,
        farthest distance)``, kept for the last camera place; None when they span a quarter turn or more."""
        cached = getattr(self, "_sector_of", None)
        if cached is not None and cached[0] == (cx, cy):
            return cached[1]
        sector = None
        if len(self.points):
            dx, dy = self.points[:, 0] - cx, self.points[:, 1] - cy
            ref = math.atan2(float(dy.mean()), float(dx.mean()))
            rel = (np.arctan2(dy, dx) - ref + np.pi) % (2 * np.pi) - np.pi
            if np.ptp(rel) < np.pi / 2:
                sector = (ref, float(rel.min()), float(rel.max()), float(np.hypot(dx, dy).max()))
        self._sector_of = ((cx, cy), sector)
        return sector


def _may_hide(sector, foot: np.ndarray, cam) -> bool:
    """Whether a footprint polygon ``foot`` (N, 2) may lie between the camera and the zone's points: not wholly
    to one side of their bearings (a polygon's bearings from a point outside it span its vertices'), nor
    wholly beyond the farthest of them (its nearest point: on one of its edges)."""
    ref, lo, hi, far = sector
    cx, cy = float(cam[0]), float(cam[1])
    dx, dy = foot[:, 0] - cx, foot[:, 1] - cy
    rel = (np.arctan2(dy, dx) - ref + np.pi) % (2 * np.pi) - np.pi
    if float(rel.max() - rel.min()) >= np.pi / 2:  # (a car beside or behind the camera: judged in full)
        return True
    return _distance_to_polygon(foot, cx, cy) <= far and float(rel.max()) >= lo and float(rel.min()) <= hi


def _circle_may_hide(sector, x_m: float, y_m: float, radius_m: float, cam) -> bool:
    """``_may_hide`` for whatever lies within ``radius_m`` of ``(x_m, y_m)``: not wholly to one side of the zone's
    bearings (the circle's bearings span ``asin(radius / distance)`` each side of its centre's), nor wholly
    beyond the farthest of its points; a circle holding the camera may."""
    ref, lo, hi, far = sector
    dx, dy = x_m - float(cam[0]), y_m - float(cam[1])
    d = math.hypot(dx, dy)
    if d <= radius_m:
        return True
    half = math.asin(radius_m / d)
    rel = (math.atan2(dy, dx) - ref + math.pi) % (2 * math.pi) - math.pi
    return d - radius_m <= far and rel + half >= lo and rel - half <= hi


def _distance_to_polygon(poly: np.ndarray, x_m: float, y_m: float) -> float:
    """The distance from a point to a polygon's outline (its nearest edge's nearest point)."""
    dx, dy = poly[:, 0] - x_m, poly[:, 1] - y_m
    ex, ey = np.roll(dx, -1) - dx, np.roll(dy, -1) - dy
    t = np.clip(-(dx * ex + dy * ey) / np.maximum(ex * ex + ey * ey, 1e-18), 0.0, 1.0)
    return float(np.min(np.hypot(dx + t * ex, dy + t * ey)))


def _chainage_on(path, x_m: float, y_m: float) -> float:
    """The chainage of a ground point on ``path``: its foot's, or, where the foot is the track's end (the point
    lies beyond it), the end's continued along its heading (a car running off a branch's end leaves it by as
    much as it runs on, so its share of a zone on the branch falls off as it goes)."""
    s = float(path.nearest(x_m, y_m)[0])
    for end in (path.chainage0_m, path.chainage_end_m):
        if abs(s - end) < 1e-9:
            ex, ey, eh = (float(v) for v in path.pose(end))
            return end + (x_m - ex) * math.cos(eh) + (y_m - ey) * math.sin(eh)
    return s


def _ndtr(x: float) -> float:
    """The standard normal distribution function at one point (scipy's ``ndtr`` without a ufunc call's cost)."""
    return 0.5 * math.erfc(-x / math.sqrt(2.0))


def _evidence(mu: float, sigma: float, v: float, half: float, intervals) -> dict:
    """The nearest end's distance to the zone along the track (0 inside), its sigma, closing speed, time to it."""
    best = None
    for a, b in intervals:
        if mu + half < a:
            d, closing = a - (mu + half), v  # the zone ahead in increasing chainage
        elif mu - half > b:
            d, closing = (mu - half) - b, -v
        else:
            d, closing = 0.0, 0.0
        if best is None or d < best[0]:
            best = (d, closing)
    d, closing = best
    ev = {"distance_m": round(d, 2), "distance_sigma_m": round(sigma, 2), "closing_speed_mps": round(closing, 2)}
    ev["time_to_zone_s"] = round(d / closing, 2) if d > 0 and closing > 0 else None
    return ev


@dataclass
class _Lost:
    """A track lost inside a zone: as last seen and when, its train's cars then (``{id: chainage}``), the newest
    track id then, and whether it may have been seen again since (``_reacquired``)."""

    track: object
    t_lost: float
    companions: dict
    newest: int
    seen_again: int | None = None  # the track it may have been seen again as


@dataclass
class _ZoneState:
    state: str = "unknown"
    clear_run: int = 0
    lost: dict = field(default_factory=dict)  # track id -> its ``_Lost``
    seen_clear_since: float | None = None


class ZoneDecider:
    """Each frame's decision for every zone (see the module docstring)."""

    def __init__(self, views: list[ZoneView], sides: TrackSides | None, car_length_m: float, body_half_width_m: float,
                 conditions_shown: tuple[str, ...], settings: ZoneSettings = ZoneSettings(), views_at=None) -> None:
        """``views_at``: the zones' views from another camera place (``TrackSides -> list[ZoneView]``), for a
        camera train that moves (``move``)."""
        self.views = views
        self.views_at = views_at
        self.sides = sides
        self.paths = dict(sides.tracks) if sides is not None else {}
        self.car_length_m = car_length_m
        self.body_half_width_m = body_half_width_m
        self.conditions_shown = tuple(conditions_shown)
        self.settings = settings
        self._states = {v.spec.zone_id: _ZoneState() for v in views}
        self._previous: dict[int, tuple[str, ...]] = {}  # track id -> the zones it was last in
        self._last: dict[int, tuple[object, float]] = {}  # track id -> (a copy of it, the time) as last decided on
        self._confirmed: list = []  # the frame before's confirmed tracks (id, line track, lateral, chainage)
        self._cache: dict = {}
        # a car this many sigmas off its estimate is that unlikely (``clear_max_probability``, one side)
        self._clear_sigmas = NormalDist().inv_cdf(1.0 - settings.clear_max_probability)

    def move(self, sides: TrackSides) -> None:
        """The camera train has moved: the zones' views from its new place (rebuilt once it has moved
        ``MOVE_M`` or turned ``MOVE_RAD``; each zone's state and tracks lost inside it kept)."""
        old = self.sides.camera if self.sides is not None else None
        cam = sides.camera
        self.sides = sides
        if old is not None and np.hypot(cam.x_m - old.x_m, cam.y_m - old.y_m) < MOVE_M \
                and abs(cam.heading_rad - old.heading_rad) < MOVE_RAD:
            return
        if self.views_at is None:
            raise ValueError("this decider was built for a standing camera (no views_at)")
        self.views = self.views_at(sides)

    def decide(self, time_s: float, tracks, conditions: dict | None = None, age_s: float | None = None) -> list[dict]:
        """The zones' decisions (JSON-ready) at ``time_s`` from the live ``tracks`` and the frame's conditions."""
        cam = np.array([self.sides.camera.x_m, self.sides.camera.y_m]) if self.sides is not None else None
        live = {t.track_id: t for t in tracks}
        live_ids = set(live)
        self._cache = {}  # this frame's tracks' line track probabilities and places, for every zone
        frame_reason = self._frame_reason(conditions, age_s)
        out = []
        now_in: dict[int, list[str]] = {}
        for view in self.views:
            st = self._states[view.spec.zone_id]
            zid = view.spec.zone_id
            for tid, zones in self._previous.items():  # confirmed tracks that ended while in this zone
                if tid not in live_ids and zid in zones:
                    track, t_lost = self._last[tid]
                    st.lost[tid] = _Lost(track, t_lost, self._companions(track), max(live_ids | {tid}))
            self._release_the_gone(view, st, time_s, live)
            raw = self._raw(view, tracks, frame_reason, cam, now_in)
            out.append(self._held(st, raw, time_s))
        self._previous = {tid: tuple(z) for tid, z in now_in.items()}
        self._confirmed = [(t.track_id, t.line_track, t.lateral_m, float(t.x[0])) for t in tracks if t.confirmed]
        self._last = {t.track_id: (snapshot(t), time_s) for t in tracks if t.track_id in now_in}
        return out

    def _companions(self, lost) -> dict:
        """The confirmed tracks of the frame before that ran beside ``lost`` as cars of its train: on its line
        track, their sides on its side line (within ``TRAIN_LATERAL_M``), within ``TRAIN_SPAN_M`` of it;
        ``{track id: chainage then}``."""
        return {tid: s for tid, line_track, lateral_m, s in self._confirmed
                if tid != lost.track_id and on_one_side_line(line_track, lateral_m, lost.line_track, lost.lateral_m)
                and abs(s - lost.x[0]) <= TRAIN_SPAN_M}

    def _release_the_gone(self, view: ZoneView, st: _ZoneState, time_s: float, live: dict) -> None:
        """Forget the tracks lost inside the zone that have surely left it (probability under
        ``clear_max_probability``): a lost car moves with the cars of its train still tracked (their mean
        displacement since the loss), or, with none left, by its own motion carried on (its sigma growing). A
        train running through a zone the camera cannot see leaves it; one that stood there stays held, unless
        the zone is one the camera can never clear (``ZoneView.static_reason``) and the car may have been seen
        again (``_reacquired``): then it holds the zone unknown, no longer occupied, and like any car lost inside
        it keeps it from clear until the zone has been seen clear for ``lost_clear_s``."""
        for tid, lost in list(st.lost.items()):
            track, t_lost = lost.track, lost.t_lost
            moved = [live[c].x[0] - then for c, then in lost.companions.items() if c in live and live[c].confirmed]
            if moved:
                now = snapshot(track)
                now.x = np.array([track.x[0] + float(np.mean(moved)), track.x[1]])
            else:
                now = predicted(track, time_s - t_lost)
                run_on(now, self.sides.joins if self.sides is not None else ())  # off a branch's end: on the track it joins
            occ = view.occupancy([now], self.paths, self._footprint_m())
            if not occ or occ[0][1] < self.settings.clear_max_probability:
                del st.lost[tid]
            elif view.static_reason is not None:
                again = live.get(lost.seen_again) if lost.seen_again is not None else None
                if again is not None and not self._may_be(now, again):  # it ran where the lost car cannot be:
                    lost.seen_again = None  # not the lost car after all (held occupied again)
                if lost.seen_again is None and time_s - t_lost <= REACQUIRE_S:
                    lost.seen_again = self._reacquired(now, lost.newest, live)

    def _reacquired(self, now, newest: int, live: dict) -> int | None:
        """The id of a confirmed live track started after the loss (its id above ``newest``) that the lost car's
        prediction ``now`` may have become (``_may_be``); None when none is."""
        return next((t.track_id for t in live.values() if t.confirmed and t.track_id > newest and self._may_be(now, t)),
                    None)

    def _may_be(self, now, t) -> bool:
        """Whether the track ``t`` may be the lost car predicted ``now``: on its line track (its side within
        ``TRAIN_LATERAL_M`` of the lost car's) or on one a switch joins to it, its chainage there (across a switch
        by the ground: ``_chainage_on``) and its speed within the tracker's gate of the prediction's."""
        if t.line_track == now.line_track:
            if not on_one_side_line(t.line_track, t.lateral_m, now.line_track, now.lateral_m):
                return False
            s, v = float(t.x[0]), float(t.x[1])
        else:
            joins = self.sides.joins if self.sides is not None else ()
            join = next((j for j in joins if {j.track_id, j.onto} == {now.line_track, t.line_track}), None)
            if join is None:
                return False
            x, y, _ = self.paths[t.line_track].pose(float(t.x[0]))
            s = _chainage_on(self.paths[now.line_track], float(x), float(y))
            v = join.direction * join.beyond * float(t.x[1])
        gate = TrackerSettings.gate_sigmas**2
        return ((s - float(now.x[0])) ** 2 <= gate * (float(now.P[0, 0]) + float(t.P[0, 0]))
                and (v - float(now.x[1])) ** 2 <= gate * (float(now.P[1, 1]) + float(t.P[1, 1])))

    def _footprint_m(self) -> float:
        return self.car_length_m + 2 * self.settings.end_margin_m

    def _raw(self, view: ZoneView, tracks, frame_reason, cam, now_in: dict) -> dict:
        """What this frame alone says of the zone."""
        s = self.settings
        # occupied: the best estimate puts a car's body in it (its length); clear: not even its length with the
        # margins at its ends may be (couplers, the footprint's own doubt); between the two: unknown
        occ = view.occupancy(tracks, self.paths, self._footprint_m(), self._cache) if self.paths else []
        body = view.occupancy([c[0] for c in occ], self.paths, self.car_length_m, self._cache) if occ else []
        for t, p, _ in occ:  # (a tentative one seen as often as a confirmation takes: a body never placed)
            if (t.confirmed or len(t.hits) >= s.hold_hits) and p >= s.clear_max_probability:
                now_in.setdefault(t.track_id, []).append(view.spec.zone_id)
        entry = {"zone": view.spec.zone_id}
        confirmed = [c for c in body if c[0].confirmed and c[1] >= s.occupied_probability]
        doubtful = [c for c in occ if c[1] >= s.clear_max_probability]
        if confirmed or doubtful:
            t, p, ev = max(confirmed or doubtful, key=lambda c: c[1])
            if confirmed:
                entry.update(state="occupied", reason=None)
            else:
                what = "a track" if t.confirmed else "an unconfirmed track"
                entry.update(state="unknown", reason=f"{what} ({t.track_id}) may be in it (probability {p:.2f})")
            entry.update(probability=round(p, 4), track=t.track_id, **ev)
            if t.train_id is not None:
                entry["train"] = t.train_id
            return entry
        reason = frame_reason or view.static_reason
        if reason is None and cam is not None:
            hider = view.hidden_by([t for t in tracks if t.confirmed], self.paths, self.car_length_m,
                                   self.body_half_width_m, cam, self._cache, self._clear_sigmas)
            if hider is not None:
                reason = f"part of it is hidden by the train of track {hider}"
        entry.update(state="unknown" if reason else "clear", reason=reason)
        return entry

    def _held(self, st: _ZoneState, raw: dict, time_s: float) -> dict:
        """The decision after this frame: ``raw`` with the hysteresis and the tracks lost inside."""
        s = self.settings
        out = dict(raw)
        if raw["state"] != "clear":
            st.clear_run, st.seen_clear_since = 0, None
            held = {k: v for k, v in st.lost.items() if v.seen_again is None}
            if raw["state"] == "unknown" and held:
                tid = max(held, key=lambda k: held[k].t_lost)
                out.update(state="occupied", reason=f"track {tid} was lost inside it ({raw['reason']})", lost_track=tid)
            elif raw["state"] == "unknown" and st.lost:
                tid = max(st.lost, key=lambda k: st.lost[k].t_lost)
                out.update(reason=f"track {tid} was lost inside it and may have been seen again as track "
                           f"{st.lost[tid].seen_again} ({raw['reason']})", lost_track=tid)
        else:
            st.clear_run += 1
            st.seen_clear_since = time_s if st.seen_clear_since is None else st.seen_clear_since
            if st.lost and time_s - st.seen_clear_since < s.lost_clear_s:
                held = {k: v for k, v in st.lost.items() if v.seen_again is None} or st.lost
                tid = max(held, key=lambda k: held[k].t_lost)
                again = st.lost[tid].seen_again
                out.update(state="occupied" if again is None else "unknown",
                           reason=f"track {tid} was lost inside it{'' if again is None else f' (seen again as {again}?)'}"
                           f", and it has been seen clear for {time_s - st.seen_clear_since:.2f} of the "
                           f"{s.lost_clear_s:g} s that show it left", lost_track=tid)
            else:
                st.lost.clear()
                if st.clear_run < s.clear_frames and st.state != "clear":
                    out.update(state=st.state, reason=f"seen clear in {st.clear_run} of the {s.clear_frames} frames in "
                               "a row that clear it")
        st.state = out["state"]
        return out

    def unknown(self, reason: str) -> list[dict]:
        """Every zone ``unknown`` for ``reason`` (a frame the decisions cannot use at all); resets the clear runs."""
        for st in self._states.values():
            st.clear_run, st.seen_clear_since = 0, None
            st.state = "occupied" if any(v.seen_again is None for v in st.lost.values()) else "unknown"
        return [{"zone": v.spec.zone_id, "state": self._states[v.spec.zone_id].state, "reason": reason} for v in self.views]

    def _frame_reason(self, conditions: dict | None, age_s: float | None) -> str | None:
        if conditions is not None:
            if conditions.get("glare"):
                return f"the frame is blinded ({conditions['saturated_share']:.0%} of it saturated)"
            light = conditions.get("light")
            if light is not None and light not in self.conditions_shown:
                if not self.conditions_shown:
                    return f"a {light} frame: the segmenter states no light it is shown to handle"
                return f"a {light} frame: the segmenter is shown to handle {', '.join(self.conditions_shown)} only"
        if age_s is not None and age_s > self.settings.max_age_s:
            return f"the frame is {age_s:.2f} s old (more than {self.settings.max_age_s:g} s)"
        return None
