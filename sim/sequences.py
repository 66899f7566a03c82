"""Moving sequences on a line's tracks, with each zone's truth (issue 18, item 7; first form).

A sequence places the camera train standing on one of the line's tracks (``--at``) and runs a
target train along another at a known motion; every frame is rendered as a ``Scene`` (the
target's track turned into the camera's level frame) and its truth gains what the zone
decisions are scored on, computed from the geometry here, never from the product's output:

- ``trains``: the target's line track, the chainages of its front and rear, its speed;
- ``zones``: for each of the line's zones, ``occupied`` (any part of the train's body footprint,
  its cars' length along the track and its body's width across, inside the zone's polygon) and
  ``visible`` with ``why`` when not (every point where a train in the zone would show its side,
  the zone's tracks sampled each metre on the body's side facing the camera, at the window
  heights, lies in the image, its band at least ``MIN_BAND_PX`` tall, at least
  ``MIN_SIDE_VIEW_DEG`` off end on, and no fixed occluder and no part of the target's body lies
  between it and the camera).

Sequences (``SEQUENCES``), the target on ``target`` (default: the nearest straight track beside
the camera's):

- ``passing``: a train passing along its whole length at a steady speed;
- ``stand``: a train running in, braking at ``STAND_BRAKE_MPS2`` to stand for the middle third of
  the frames, moving off at that rate and running on (its speed no more than lets it stop in time);
- ``pillar``: ``passing`` with a pillar between the tracks hiding it for some frames;
- ``glare``: ``passing`` with the target's headlights on and some frames overexposed;
- ``dropped``: ``passing`` with frames missing (the frame times jump);
- ``moving``: ``passing`` seen from a camera train standing at a signal for the first quarter
  of the frames, then moving off along its track (accelerating at ``MOVE_OFF_MPS2`` up to
  ``MOVE_OFF_MAX_MPS``); its odometry (chainage at ``ODOMETRY_HZ``, with noise of
  ``ODOMETRY_NOISE_M``) is written beside the frames (``odometry.jsonl``) and each frame's truth
  says where the camera was (``camera_chainage_m``).

- ``following``: ``passing`` towards the camera with a second train as long 40-60 m behind the first at its
  speed (no faster than service braking at ``STAND_BRAKE_MPS2`` stops the second within that gap); two trains
  on one track, each car drawn as a body of its own, a footprint each in the zones' truth;
- ``crossover``: a train on ``target`` running towards the camera's track takes the crossover that
  joins them (``crossover_route``), brakes to stand on it (``CROSSOVER_STAND``) and backs out the way it
  came; each car is drawn as its own straight body, the chord through its bogie centres on the curved
  track (``Scene.car_tracks``), and the truth's ``trains`` gives each car's line track (``cars``).

The other sequences run on straight tracks (one straight body for the whole train): a target track
that curves where the train would run is refused.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from calib.level import project_level_points
from calib.track_geometry import CameraOnTrack, TrackPath, body_in_polygon, join_at, point_in_polygon, segments_cross
from sim.rig import Rig
from sim.scene import Lighting, Occluder, Scene, Track, TrainGeometry
from sim.sensor import Sensor

__all__ = ["SEQUENCES", "MIN_BAND_PX", "MIN_SIDE_VIEW_DEG", "LineSequence", "line_sequence"]

SEQUENCES = ("passing", "stand", "pillar", "glare", "dropped", "moving", "crossover", "following")
MIN_BAND_PX = 12.0  # a window band this tall at least is within reach (as the product's zones rule says it)
MIN_SIDE_VIEW_DEG = 1.0
_STEP_M = 1.0
STAND_BRAKE_MPS2 = 1.0  # a metro's service braking and moving off (stand)
MOVE_OFF_MPS2, MOVE_OFF_MAX_MPS = 0.8, 10.0  # a metro train moving off from a signal
ODOMETRY_HZ, ODOMETRY_NOISE_M = 20.0, 0.02


@dataclass(frozen=True)
class LineSequence:
    """Rendered-to-be frames: ``(scene, sensor, time_s, truth)`` each, and the camera on the line."""

    frames: list
    camera: CameraOnTrack
    at: str  # ``TRACK:CHAINAGE_M[:down]``, as ``estimate run --at`` takes it
    target_track: str
    added_occluders: tuple = ()  # ``(footprint (N, 2), top_m)`` in the world but not in the line (a survey adds them)
    odometry: tuple = ()  # ``(time_s, chainage_m)`` samples of a moving camera train (empty: it stands)


def _footprint_points(path: TrackPath, rear_m: float, front_m: float, half_width_m: float) -> np.ndarray:
    lo, hi = min(rear_m, front_m), max(rear_m, front_m)
    s = np.linspace(lo, hi, max(int(np.ceil((hi - lo) / 0.25)) + 1, 2))
    x, y, h = path.pose(s)
    nx, ny = -np.sin(h), np.cos(h)
    return np.concatenate([np.stack([x + o * nx, y + o * ny], 1) for o in (-half_width_m, 0.0, half_width_m)])


class _ZoneTruth:
    """A zone's occupancy and visibility for one camera place (the static part computed once)."""

    def __init__(self, zone, paths: dict, camera: CameraOnTrack, rig: Rig, geometry: TrainGeometry, occluders):
        self.zone_id = zone.zone_id
        self.polygon = zone.ground_polygon(paths)
        half = geometry.body_width_m / 2
        pts, heads = [], []
        for path in paths.values():
            s = np.arange(path.chainage0_m, path.chainage_end_m, _STEP_M)
            inside = body_in_polygon(path, s, half, self.polygon)
            if not inside.any():
                continue
            x, y, h = path.pose(s[inside])
            left = (-(camera.x_m - x) * np.sin(h) + (camera.y_m - y) * np.cos(h)) > 0
            o = np.where(left, half, -half)
            pts.append(np.stack([x - o * np.sin(h), y + o * np.cos(h)], 1))
            heads.append(h)
        self.points = np.concatenate(pts) if pts else np.zeros((0, 2))
        self.static_why = self._static_why(np.concatenate(heads) if heads else np.zeros(0), camera, rig, geometry,
                                           occluders)
        self.camera = np.array([camera.x_m, camera.y_m])

    def _static_why(self, heads, camera, rig, geometry, occluders) -> str | None:
        if not len(self.points):
            return "no track runs through it"
        X, Z = camera.to_level(self.points[:, 0], self.points[:, 1])
        W, H = rig.camera.image_size_px
        rows = []
        for above in (geometry.window_bottom_above_rail_m, geometry.window_bottom_above_rail_m + geometry.window_height_m):
            p = np.stack([X, np.full(len(X), rig.height_above_rail_m - above), Z], 1)
            rows.append(project_level_points(rig.camera, p, rig.pitch_rad, rig.roll_rad))
        bot, top = rows
        with np.errstate(invalid="ignore"):
            seen = (Z > 0) & np.all(np.isfinite(bot) & np.isfinite(top), 1) & (top[:, 1] >= 0) & (bot[:, 1] <= H - 1) \
                & (bot[:, 0] >= 0) & (bot[:, 0] <= W - 1) & (top[:, 0] >= 0) & (top[:, 0] <= W - 1)
        if not seen.all():
            return "out of view"
        if np.any(bot[:, 1] - top[:, 1] < MIN_BAND_PX):
            return "beyond reach"
        ray = np.arctan2(self.points[:, 1] - camera.y_m, self.points[:, 0] - camera.x_m)
        if np.any(np.abs(np.sin(ray - heads)) < np.sin(np.radians(MIN_SIDE_VIEW_DEG))):
            return "end on"
        cam = np.array([camera.x_m, camera.y_m])
        for footprint, top_m in occluders:
            if top_m < geometry.window_bottom_above_rail_m:
                continue
            if segments_cross(cam, self.points, footprint).any():
                return "hidden by a fixed occluder"
        return None

    def truth(self, footprint) -> dict:
        """``{"zone", "occupied", "visible", "why"}`` with the target's footprint points (None: no train; a list:
        one footprint a train)."""
        feet = [] if footprint is None else footprint if isinstance(footprint, list) else [footprint]
        occupied = any(point_in_polygon(f[:, 0], f[:, 1], self.polygon).any() for f in feet)
        why = self.static_why
        if why is None and not occupied:
            for f in feet:  # a train's body between the camera and a point of the zone (its own points excepted)
                hull = _outline(f)
                hidden = segments_cross(self.camera, self.points, hull)
                inside = point_in_polygon(self.points[:, 0], self.points[:, 1], hull)
                if (hidden & ~inside).any():
                    why = "hidden by the train"
                    break
        return {"zone": self.zone_id, "occupied": occupied, "visible": why is None, "why": why}


def _seen_from(cam: CameraOnTrack, occ_ground, line, paths: dict, rig: Rig, geometry: TrainGeometry):
    """The occluders (``(footprint, top_m)`` in the ground) in the camera's level frame and the zones' truths
    from ``cam``."""
    occ = []
    for fp, top in occ_ground:
        for a, b in zip(fp, np.roll(fp, -1, axis=0)):
            (x0, x1), (z0, z1) = cam.to_level(np.array([a[0], b[0]]), np.array([a[1], b[1]]))
            occ.append(Occluder(float(x0), float(z0), float(x1), float(z1), top))
    return tuple(occ), [_ZoneTruth(z, paths, cam, rig, geometry, occ_ground) for z in line.zones]


def _outline(footprint: np.ndarray) -> np.ndarray:
    """The footprint's outline: its points' left edge forwards, right edge back (they come as three rows)."""
    n = len(footprint) // 3
    return np.concatenate([footprint[:n], footprint[2 * n:][::-1]])


def _level_track(camera: CameraOnTrack, path: TrackPath, s_ref: float, sign: float) -> Track:
    x, y, h = (float(v) for v in path.pose(s_ref))
    X0, Z0 = camera.to_level(x, y)
    X1, Z1 = camera.to_level(x + sign * np.cos(h), y + sign * np.sin(h))
    return Track(float(X0), float(Z0), float(np.degrees(np.arctan2(X1 - X0, Z1 - Z0))))


def _straight_between(path: TrackPath, a: float, b: float) -> bool:
    edges = np.cumsum([0.0] + [length for length, _ in path.pieces]) + path.chainage0_m
    lo, hi = min(a, b), max(a, b)
    return all(abs(k) < 1e-12 for (length, k), s0, s1 in zip(path.pieces, edges[:-1], edges[1:]) if s1 > lo and s0 < hi)


def _from_rest(dt: float, accel_mps2: float, top_mps: float) -> tuple[float, float]:
    """The run (m) and speed (m/s) ``dt`` seconds after moving off from rest at ``accel_mps2`` up to ``top_mps``."""
    ramp = top_mps / accel_mps2
    if dt <= ramp:
        return accel_mps2 * dt**2 / 2, accel_mps2 * dt
    return top_mps * ramp / 2 + top_mps * (dt - ramp), top_mps


def _line_occluders(line) -> list:
    """The line's fixed occluders as ``(footprint (N, 2), top_m)``."""
    return [(np.array([(p.x_m, p.y_m) for p in o.footprint]), o.top_m) for o in line.occluders]


@dataclass(frozen=True)
class _Route:
    """A train's way over several of the line's tracks as one path (chainage 0 at its start) and its legs:
    ``(track_id, route_from_m, route_to_m, line_from_m, direction)``, the line chainage running with the
    route's (direction +1) or against it (-1)."""

    path: TrackPath
    legs: tuple

    def on_line(self, r_m: float) -> tuple[str, float, float]:
        """``(track_id, chainage_m, direction)`` of route chainage ``r_m`` (the last leg continued)."""
        for track_id, r0, r1, c0, d in self.legs:
            if r_m < r1 or track_id == self.legs[-1][0]:
                return track_id, c0 + d * (r_m - r0), d
        raise AssertionError("unreachable")


def crossover_route(line, paths: dict, from_track: str, to_track: str, run_in_m: float = 150.0,
                    run_out_m: float = 60.0) -> _Route:
    """The way of a train on ``from_track`` taking the crossover (a branch with a switch on each track) onto
    ``to_track``: ``run_in_m`` on ``from_track`` up to its switch, the branch, ``run_out_m`` beyond the other."""
    by_branch: dict = {}
    for t in line.turnouts:
        by_branch.setdefault(t.branch, {})[t.track] = t
    pairs = [(b, ts[from_track], ts[to_track]) for b, ts in by_branch.items() if from_track in ts and to_track in ts]
    if not pairs:
        raise ValueError(f"line {line.line_id}: no crossover joins {from_track!r} and {to_track!r}")
    branch, w_in, w_out = pairs[0]
    b, t_in, t_out = paths[branch], paths[from_track], paths[to_track]
    # the joins say which way a car runs off the branch onto each track: the route comes the other way on the first
    j_in = join_at(branch, b, w_in.branch_end, from_track, t_in, w_in.chainage_m)
    j_out = join_at(branch, b, w_out.branch_end, to_track, t_out, w_out.chainage_m)
    b_from, b_to, d_b = j_in.end_chainage_m, j_out.end_chainage_m, j_out.beyond
    d_in, d_out = -j_in.direction, j_out.direction
    s0 = float(np.clip(w_in.chainage_m - d_in * run_in_m, t_in.chainage0_m, t_in.chainage_end_m))
    s1 = float(np.clip(w_out.chainage_m + d_out * run_out_m, t_out.chainage0_m, t_out.chainage_end_m))
    parts = [(from_track, t_in, s0, w_in.chainage_m, d_in), (branch, b, b_from, b_to, d_b),
             (to_track, t_out, w_out.chainage_m, s1, d_out)]
    pieces, legs, r = [], [], 0.0
    for track_id, path, c0, c1, d in parts:
        legs.append((track_id, r, r + abs(c1 - c0), c0, d))
        r += abs(c1 - c0)
        pieces += [(float(length), float(k)) for length, k in path.pieces_between(c0, c1)]
    x, y, h = t_in.pose(s0)
    return _Route(TrackPath(float(x), float(y), float(h) + (0.0 if d_in > 0 else np.pi), 0.0, tuple(pieces)), tuple(legs))


BOGIE_PITCH_SHARE = 0.71  # a metro car's bogie centres, as a share of its length (15.7 m of 22 m)
CROSSOVER_STAND = (0.4, 0.55)  # crossover: the train stands on the crossover over these shares of the run


def _car_chords(route: TrackPath, centres: np.ndarray, geometry: TrainGeometry) -> list[tuple[np.ndarray, np.ndarray]]:
    """Each car's body as ``(rear, front)`` ground points: the chord through its bogie centres on the route,
    the body's length along it about the chord's middle."""
    half_pitch, half = BOGIE_PITCH_SHARE * geometry.car_length_m / 2, geometry.car_length_m / 2
    out = []
    for c in centres:
        x, y, _ = route.pose(np.array([c - half_pitch, c + half_pitch]))
        mid = np.array([x.mean(), y.mean()])
        u = np.array([x[1] - x[0], y[1] - y[0]])
        u /= np.linalg.norm(u)
        out.append((mid - u * half, mid + u * half))
    return out


def _chord_footprint(chords: list, half_width_m: float) -> np.ndarray:
    """``_footprint_points`` of cars on chords (given car 0 first): three rows (left, centre, right), each
    running from the train's rear to its front car by car."""
    rows = [[], [], []]
    for rear, front in reversed(chords):
        e = front - rear
        n_pts = max(int(np.ceil(np.linalg.norm(e) / 0.25)) + 1, 2)
        along = rear + np.linspace(0.0, 1.0, n_pts)[:, None] * e
        left = np.array([-e[1], e[0]]) / np.linalg.norm(e)
        for row, o in zip(rows, (-half_width_m, 0.0, half_width_m)):
            row.append(along + o * left)
    return np.concatenate([np.concatenate(r) for r in rows])


def _crossover(line, paths, at_track, at_chainage_m, camera, target, rig, geometry, n_frames, fps, rng, n_cars,
               lighting) -> LineSequence:
    """``crossover``: a train on ``target`` running towards the camera's track takes the crossover, brakes to
    stand on it (``CROSSOVER_STAND``), then backs out onto ``target`` the way it came (its lights stay where
    they were: headlights on car 0, tail lights on the last car)."""
    route = crossover_route(line, paths, target, at_track)
    legs = route.legs
    pitch = geometry.car_length_m + geometry.car_gap_m
    duration = (n_frames - 1) / fps
    t_stand, t_go = CROSSOVER_STAND[0] * duration, CROSSOVER_STAND[1] * duration
    speed = min(float(rng.uniform(6.0, 8.0)), STAND_BRAKE_MPS2 * t_stand)
    brake = speed / STAND_BRAKE_MPS2
    approach = speed * (t_stand - brake) + speed * brake / 2
    branch_m = legs[1][2] - legs[1][1]
    stand_front = legs[1][1] + min(0.8 * approach, branch_m - 8.0)  # the front stands on the crossover
    start = stand_front - approach
    if stand_front - geometry.car_length_m / 2 < legs[1][1]:  # the first car's centre never on the crossover
        need = int(np.ceil(np.sqrt(geometry.car_length_m / (0.8 * STAND_BRAKE_MPS2)) / CROSSOVER_STAND[0] * fps)) + 1
        raise ValueError(f"frames: a train braking at {STAND_BRAKE_MPS2:g} m/s^2 to stand on the crossover needs "
                         f"at least {need} frames at {fps:g} frames/s, got {n_frames}")
    train_m = n_cars * pitch - geometry.car_gap_m
    if start - train_m < 0.0:  # its rear off the route's start (the line's track)
        raise ValueError(f"frames: {n_frames} frames at {fps:g} frames/s run the train in from beyond the route's "
                         f"start ({legs[0][0]} at {legs[0][3]:g} m); use fewer")

    def run_of(t: float) -> tuple[float, float]:
        if t <= t_stand - brake:
            return speed * t, speed
        if t <= t_stand:
            dt = t - (t_stand - brake)
            return speed * (t_stand - brake) + speed * dt - STAND_BRAKE_MPS2 * dt**2 / 2, speed - STAND_BRAKE_MPS2 * dt
        if t <= t_go:
            return approach, 0.0
        back, v = _from_rest(t - t_go, STAND_BRAKE_MPS2, speed)
        return approach - back, -v

    occ_ground = _line_occluders(line)
    occluders, zones = _seen_from(camera, occ_ground, line, paths, rig, geometry)
    light = lighting or Lighting()
    seed = int(rng.integers(1 << 30))
    frames = []
    for t in np.arange(n_frames) / fps:
        run, v = run_of(float(t))
        front = start + run
        centres = front - geometry.car_length_m / 2 - pitch * np.arange(n_cars)
        chords = _car_chords(route.path, centres, geometry)
        tracks = []
        for rear, fr in chords:
            (X0, X1), (Z0, Z1) = camera.to_level(np.array([rear[0], fr[0]]), np.array([rear[1], fr[1]]))
            tracks.append(Track(float(X1), float(Z1), float(np.degrees(np.arctan2(X1 - X0, Z1 - Z0)))))
        scene = Scene(geometry, tracks[0], n_cars=n_cars, lighting=light, occluders=occluders, seed=seed,
                      car_tracks=tuple(tracks))
        cars = []
        for c, (rear, fr) in zip(centres, chords):
            track_id, chainage, d = route.on_line(float(c))
            mid = (rear + fr) / 2
            cars.append({"line_track": track_id, "centre_chainage_m": round(chainage, 3), "speed_mps": round(d * v, 3) + 0.0,
                         "distance_m": round(float(np.hypot(mid[0] - camera.x_m, mid[1] - camera.y_m)), 3)})
        foot = _chord_footprint(chords, geometry.body_width_m / 2)
        truth = {"trains": [{"line_track": cars[0]["line_track"], "speed_mps": cars[0]["speed_mps"], "cars": cars,
                             "route_front_m": round(float(front), 3)}],
                 "zones": [z.truth(foot) for z in zones], "sequence": "crossover", "overexposed": False,
                 "camera_chainage_m": round(float(at_chainage_m), 4)}
        frames.append((scene, Sensor(), float(t), truth))
    return LineSequence(frames, camera, f"{at_track}:{at_chainage_m:g}", target)


def line_sequence(line, at_track: str, at_chainage_m: float, rig: Rig, geometry: TrainGeometry, name: str,
                  n_frames: int, fps: float, rng: np.random.Generator, target: str | None = None,
                  n_cars: int = 3, lighting: Lighting | None = None) -> LineSequence:
    """The frames of sequence ``name`` on ``line`` (a loaded ``Line``), the camera standing on ``at_track`` at
    ``at_chainage_m`` facing increasing chainage."""
    if name not in SEQUENCES:
        raise ValueError(f"sequence: must be one of {', '.join(SEQUENCES)}, got {name!r}")
    if n_frames < 3:
        raise ValueError(f"frames: a sequence needs at least 3, got {n_frames}")
    paths = {t.track_id: t.path() for t in line.tracks}
    if at_track not in paths:
        raise ValueError(f"--at: no track {at_track!r} on line {line.line_id}")
    camera = CameraOnTrack.on(paths[at_track], at_chainage_m)
    if target is None:  # the nearest other track beside the camera's, straight there
        def distance(k):
            x, y, _ = paths[k].pose(paths[k].nearest(camera.x_m, camera.y_m)[0])
            return float(np.hypot(x - camera.x_m, y - camera.y_m))
        target = min((k for k in paths if k != at_track), key=distance)
    if target not in paths:
        raise ValueError(f"target: no track {target!r} on line {line.line_id}")
    if name == "crossover":
        return _crossover(line, paths, at_track, at_chainage_m, camera, target, rig, geometry, n_frames, fps, rng,
                          n_cars, lighting)
    path = paths[target]
    pitch = geometry.car_length_m + geometry.car_gap_m
    length = n_cars * pitch - geometry.car_gap_m
    # the train runs towards the camera or away from it at a metro's speed in a turnout area, its middle passing
    # a point in the middle of the camera's view (50-70 m ahead) half way through the sequence (at its stand)
    s_cam = float(path.nearest(camera.x_m, camera.y_m)[0])
    sign = -1.0 if rng.uniform() < 0.5 else 1.0
    speed = float(rng.uniform(8.0, 16.0))
    gap = float(rng.uniform(40.0, 60.0)) if name == "following" else 0.0
    if name == "following":  # a second train ``gap`` behind the first at its speed: no faster than service braking
        sign, speed = -1.0, min(speed, float(np.sqrt(2 * STAND_BRAKE_MPS2 * gap)))  # stops it within that gap
    duration = (n_frames - 1) / fps
    stand = (duration / 3, 2 * duration / 3) if name == "stand" else None
    if stand:  # it brakes to stand and moves off at a metro's service rate: no faster than it can stop in time
        speed = min(speed, STAND_BRAKE_MPS2 * stand[0])

    def run_of(t: float) -> tuple[float, float]:
        """The train's run (m) since the start and its speed (m/s) at ``t``."""
        if not stand:
            return speed * t, speed
        a, brake = STAND_BRAKE_MPS2, speed / STAND_BRAKE_MPS2
        t0 = stand[0] - brake  # braking from here to the stand
        stop = speed * t0 + speed * brake / 2
        if t <= t0:
            return speed * t, speed
        if t <= stand[0]:
            dt = t - t0
            return speed * t0 + speed * dt - a * dt**2 / 2, speed - a * dt
        if t <= stand[1]:
            return stop, 0.0
        run, v = _from_rest(t - stand[1], a, speed)
        return stop + run, v

    middle = s_cam + float(rng.uniform(50.0, 70.0))
    total = run_of(duration)[0]
    start = middle - sign * total / 2 + sign * length / 2  # the front's chainage at the start
    end = start + sign * total
    behind = -(length + gap) if name == "following" else 0.0  # the second train's front behind the first's
    if not _straight_between(path, min(start, end) - length - abs(behind), max(start, end) + length + abs(behind)):
        raise ValueError(f"target track {target!r} curves where the train would run: {name} runs on straight "
                         "tracks only (--sequence crossover runs a train over the crossover)")
    light = lighting or Lighting(headlights=name == "glare" and sign < 0)
    occ_ground = _line_occluders(line)
    added = []
    if name == "pillar":  # a pillar between the tracks 27 m ahead, hiding the target's side 33-36 m ahead
        mid = camera.to_ground(0.0, 27.0)
        y = (camera.y_m + float(path.pose(s_cam)[1])) / 2
        fp = np.array([[mid[0], y + 0.3], [mid[0] + 2.5, y + 0.3], [mid[0] + 2.5, y - 0.3], [mid[0], y - 0.3]])
        occ_ground.append((fp, 5.0))
        added.append((fp, 5.0))
    cam_path = paths[at_track]

    def camera_chainage(t: float) -> float:
        """The camera train's chainage at ``t``: standing, or (``moving``) moving off after a quarter of the run."""
        if name != "moving" or t <= duration / 4:
            return at_chainage_m
        return at_chainage_m + _from_rest(t - duration / 4, MOVE_OFF_MPS2, MOVE_OFF_MAX_MPS)[0]

    def seen_from(cam: CameraOnTrack):
        return _seen_from(cam, occ_ground, line, paths, rig, geometry)

    occluders, zones = seen_from(camera)
    step = 1.0 / fps
    times = np.arange(n_frames) * step
    if name == "dropped":  # a few runs of two to five frames missing: the clock jumps over them
        keep = np.ones(n_frames + 12, bool)
        for k in rng.choice(np.arange(5, n_frames), 3, replace=False):
            keep[k:k + int(rng.integers(2, 6))] = False
        times = (np.flatnonzero(keep)[:n_frames]) * step
    glare = set(rng.choice(n_frames, max(n_frames // 12, 1), replace=False).tolist()) if name == "glare" else set()
    track = _level_track(camera, path, start, sign)
    seed = int(rng.integers(1 << 30))
    frames = []
    for i, t in enumerate(times):
        s_cam_now = camera_chainage(float(t))
        if s_cam_now != at_chainage_m:  # the camera train has moved: the world from its place now
            cam_now = CameraOnTrack.on(cam_path, s_cam_now)
            occluders, zones = seen_from(cam_now)
            track = _level_track(cam_now, path, start, sign)
        moved, v = run_of(float(t))
        v *= sign
        s_front = start + sign * moved
        rear = s_front - sign * length
        scene = Scene(geometry, track, front_m=moved, n_cars=n_cars, lighting=light, occluders=occluders, seed=seed)
        fronts = [s_front] + ([s_front - behind] if behind else [])
        if behind:  # two trains on one straight track: each car a body of its own (Scene.car_tracks)
            here = cam_now if s_cam_now != at_chainage_m else camera
            cars = [_level_track(here, path, f - sign * k * pitch, sign) for f in fronts for k in range(n_cars)]
            scene = replace(scene, n_cars=len(cars), car_tracks=tuple(cars), track=cars[0], front_m=0.0)
        sensor = Sensor(exposure=4.0 if i in glare else 1.0)
        feet = [_footprint_points(path, f - sign * length, f, geometry.body_width_m / 2) for f in fronts]
        truth = {"trains": [{"line_track": target, "front_chainage_m": round(float(f), 3),
                             "rear_chainage_m": round(float(f - sign * length), 3), "speed_mps": round(float(v), 3),
                             "car_centres_m": [round(float(f - sign * (k * pitch + geometry.car_length_m / 2)), 3)
                                               for k in range(n_cars)]} for f in fronts],
                 "zones": [z.truth(feet) for z in zones], "sequence": name, "overexposed": i in glare,
                 "camera_chainage_m": round(s_cam_now, 4)}
        frames.append((scene, sensor, float(t), truth))
    at = f"{at_track}:{at_chainage_m:g}"
    odometry = ()
    if name == "moving":
        ts = np.arange(0.0, float(times[-1]) + 0.1 + 1e-9, 1.0 / ODOMETRY_HZ)
        odometry = tuple((round(float(t), 4), round(camera_chainage(float(t)) + float(rng.normal(0, ODOMETRY_NOISE_M)), 4))
                         for t in ts)
    return LineSequence(frames, camera, at, target, tuple(added), odometry)
