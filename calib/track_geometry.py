"""Track geometry in a line's ground frame: straight pieces and circular arcs (pure: no I/O).

The ground frame (docs/conventions.md, "Ground frame"): ``x_g``, ``y_g`` horizontal, ``z_g``
up; a track's heading is the angle of its direction of increasing chainage from ``x_g``,
positive towards ``y_g`` (counter-clockwise seen from above). A piece's curvature is positive
when it curves to the left (towards increasing heading); a straight piece has curvature 0.

A ``TrackPath`` is a track's centre line: where it starts (a point, a heading, a chainage)
and its pieces in order. ``pose`` gives the point and heading at chainages, ``nearest`` the
chainage and signed lateral offset (positive to the left) of ground points.

``CameraOnTrack`` is where the ranging camera stands: on a track at a chainage, facing up
(increasing chainage) or down, with its mounting's lateral offset and yaw; it maps the level
frame's horizontal plane (X right, Z forward) into the ground frame and back.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["TrackPath", "CameraOnTrack", "Join", "join_at", "polygon_is_simple", "point_in_polygon", "wrap_angle"]


def wrap_angle(a):
    """Angles wrapped into [-pi, pi)."""
    return (np.asarray(a, np.float64) + np.pi) % (2 * np.pi) - np.pi


@dataclass(frozen=True)
class TrackPath:
    """A track's centre line: a start pose and pieces of constant curvature.

    ``pieces``: ``(length_m, curvature_per_m)`` in order along increasing chainage.
    """

    x0_m: float
    y0_m: float
    heading0_rad: float
    chainage0_m: float
    pieces: tuple[tuple[float, float], ...]

    def __post_init__(self) -> None:
        if not self.pieces:
            raise ValueError("a track needs at least one piece")
        if any(length <= 0 for length, _ in self.pieces):
            raise ValueError("every piece needs a positive length")
        starts = [(self.x0_m, self.y0_m, self.heading0_rad)]
        for length, k in self.pieces:
            starts.append(_advance(*starts[-1], length, k))
        object.__setattr__(self, "_starts", tuple(starts))
        object.__setattr__(self, "_edges", np.cumsum([0.0] + [length for length, _ in self.pieces]))

    @property
    def length_m(self) -> float:
        return float(sum(length for length, _ in self.pieces))

    @property
    def chainage_end_m(self) -> float:
        return self.chainage0_m + self.length_m

    def pose(self, chainage_m):
        """``(x_m, y_m, heading_rad)`` at chainages (arrays of their shape); beyond the ends the end pieces
        are continued (callers clamp where that is wrong)."""
        s = np.asarray(chainage_m, np.float64) - self.chainage0_m
        if len(self.pieces) == 1:
            x, y, h = _advance(*self._starts[0], s, self.pieces[0][1])
            return x, y, h
        x = np.empty_like(s)
        y = np.empty_like(s)
        h = np.empty_like(s)
        edges = self._edges
        idx = np.clip(np.searchsorted(edges, s, side="right") - 1, 0, len(self.pieces) - 1)
        for i, (_, k) in enumerate(self.pieces):
            sel = idx == i
            if np.any(sel):
                x[sel], y[sel], h[sel] = _advance(*self._starts[i], s[sel] - edges[i], k)
        return x, y, h

    def pieces_between(self, from_m: float, to_m: float) -> list[tuple[float, float]]:
        """The pieces ``(length_m, curvature_per_m)`` met running from chainage ``from_m`` to ``to_m`` (either
        way; running towards decreasing chainage, each curvature changes sign): a route's part on this track."""
        lo, hi = sorted((float(from_m), float(to_m)))
        out = []
        for (length, k), s0 in zip(self.pieces, self._edges[:-1] + self.chainage0_m):
            a, b = max(lo, s0), min(hi, s0 + length)
            if b - a > 1e-9:
                out.append((b - a, k))
        return out if from_m <= to_m else [(length, -k) for length, k in reversed(out)]

    def nearest(self, x_m, y_m):
        """``(chainage_m, lateral_m, heading_rad)`` of each ground point's foot on the track: the chainage
        of the nearest centre-line point (clamped to the track), the signed distance to it (positive to
        the left of the direction of increasing chainage) and the track's heading there."""
        return self.feet(x_m, y_m)[:3]

    def feet(self, x_m, y_m):
        """``nearest``'s ``(chainage_m, lateral_m, heading_rad)`` and the feet themselves, ``(x_m, y_m)``."""
        px = np.asarray(x_m, np.float64)
        py = np.asarray(y_m, np.float64)
        best = None  # (distance, chainage from the start, foot x, foot y, heading) of the nearest piece so far
        for i, (length, k) in enumerate(self.pieces):
            x0, y0, h0 = self._starts[i]
            c0, s0 = math.cos(h0), math.sin(h0)  # (scalars: math, not numpy's per-call cost)
            if abs(k) < 1e-12:  # a straight piece: a projection
                t = np.clip((px - x0) * c0 + (py - y0) * s0, 0.0, length)
                fx, fy, fh = x0 + t * c0, y0 + t * s0, np.full(t.shape, h0)
            else:
                r = 1.0 / k  # signed: the centre lies to the left for k > 0
                cx, cy = x0 - r * s0, y0 + r * c0
                # angle swept from the start, in the direction of travel
                a0 = math.atan2(y0 - cy, x0 - cx)
                a = np.arctan2(py - cy, px - cx)
                swept = ((a - a0) * math.copysign(1.0, k) + np.pi) % (2 * np.pi) - np.pi
                swept %= 2 * np.pi
                span = length * abs(k)
                # beyond the arc's end: the nearer end (over the unswept part of the circle)
                past = swept > span
                back = 2 * np.pi - swept
                swept = np.where(past & (swept - span > back), 0.0, np.where(past, span, swept))
                t = swept / abs(k)
                fx, fy, fh = _advance(x0, y0, h0, t, k)
            here = (np.hypot(px - fx, py - fy), self._edges[i] + t, fx, fy, fh)
            if best is None:
                best = here
            else:
                better = here[0] < best[0]
                best = tuple(np.where(better, new, old) for new, old in zip(here, best))
        _, s, fx, fy, fh = best
        lateral = -(px - fx) * np.sin(fh) + (py - fy) * np.cos(fh)
        return s + self.chainage0_m, lateral, fh, fx, fy


@dataclass(frozen=True)
class CameraOnTrack:
    """The camera's optical centre and forward heading in the ground frame.

    ``x_m, y_m``: the optical centre; ``heading_rad``: the level frame's Z axis (forward), from
    ground x towards ground y. Level X (right) is then ``(sin h, -cos h)``, level Z ``(cos h, sin h)``.
    """

    x_m: float
    y_m: float
    heading_rad: float

    @classmethod
    def on(cls, path: TrackPath, chainage_m: float, facing_up: bool = True, lateral_offset_right_m: float = 0.0,
           yaw_right_rad: float = 0.0) -> CameraOnTrack:
        """A camera on ``path`` at ``chainage_m``, facing increasing chainage (``facing_up``) or decreasing,
        its optical centre ``lateral_offset_right_m`` right of the centre line and its axis turned
        ``yaw_right_rad`` to the right of the direction of travel."""
        x, y, h = (float(v) for v in path.pose(chainage_m))
        if not facing_up:
            h += np.pi
        h = float(wrap_angle(h))
        right = np.array([np.sin(h), -np.cos(h)])
        return cls(float(x + lateral_offset_right_m * right[0]), float(y + lateral_offset_right_m * right[1]),
                   float(wrap_angle(h - yaw_right_rad)))

    def to_ground(self, x_level, z_level):
        """Ground ``(x_m, y_m)`` of level-frame horizontal points ``(X, Z)``."""
        X = np.asarray(x_level, np.float64)
        Z = np.asarray(z_level, np.float64)
        c, s = np.cos(self.heading_rad), np.sin(self.heading_rad)
        return self.x_m + X * s + Z * c, self.y_m - X * c + Z * s

    def to_level(self, x_m, y_m):
        """Level-frame ``(X, Z)`` of ground points."""
        dx = np.asarray(x_m, np.float64) - self.x_m
        dy = np.asarray(y_m, np.float64) - self.y_m
        c, s = np.cos(self.heading_rad), np.sin(self.heading_rad)
        return dx * s - dy * c, dx * c + dy * s


@dataclass(frozen=True)
class Join:
    """Where a track ends on another (a branch's end at its switch): a car running off ``track_id`` past
    ``end_chainage_m`` (its ``beyond``: +1 past the end of increasing chainage, -1 past the start) runs on along
    ``onto`` from ``onto_chainage_m``, towards its increasing chainage (``direction`` +1) or decreasing (-1)."""

    track_id: str
    end_chainage_m: float
    beyond: float
    onto: str
    onto_chainage_m: float
    direction: float

    def carry(self, chainage_m: float, speed_mps: float) -> tuple[float, float] | None:
        """``(chainage_m, speed_mps)`` on ``onto`` of a car at ``chainage_m`` on ``track_id`` moving at
        ``speed_mps`` along it, when it has run past the end; None while it has not."""
        past = self.beyond * (chainage_m - self.end_chainage_m)
        if past <= 0:
            return None
        return self.onto_chainage_m + self.direction * past, self.direction * self.beyond * speed_mps


def join_at(branch_id: str, branch: TrackPath, branch_end: str, onto_id: str, onto: TrackPath, chainage_m: float) -> Join:
    """The ``Join`` of a branch's ``branch_end`` ("start" or "end") with track ``onto`` at ``chainage_m``: the car
    runs on along ``onto`` the way the branch's heading there points."""
    beyond = 1.0 if branch_end == "end" else -1.0
    end = branch.chainage_end_m if beyond > 0 else branch.chainage0_m
    exit_heading = float(branch.pose(end)[2]) + (0.0 if beyond > 0 else math.pi)
    direction = 1.0 if math.cos(exit_heading - float(onto.pose(chainage_m)[2])) > 0 else -1.0
    return Join(branch_id, float(end), beyond, onto_id, float(chainage_m), direction)


def _advance(x0, y0, h0, t, k):
    """The pose ``t`` metres on from ``(x0, y0, h0)`` along constant curvature ``k``."""
    t = np.asarray(t, np.float64)
    h0 = float(h0)
    if abs(k) < 1e-12:
        return x0 + t * math.cos(h0), y0 + t * math.sin(h0), h0 + 0.0 * t
    h = h0 + k * t
    return x0 + (np.sin(h) - math.sin(h0)) / k, y0 - (np.cos(h) - math.cos(h0)) / k, h


def _segments_cross(p1, p2, q1, q2) -> bool:
    """Whether closed segments p1-p2 and q1-q2 share a point."""
    def orient(a, b, c):
        v = (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])
        return 0 if abs(v) < 1e-12 else (1 if v > 0 else -1)

    def on(a, b, c):  # c on segment a-b, given collinear
        return min(a[0], b[0]) - 1e-12 <= c[0] <= max(a[0], b[0]) + 1e-12 and \
            min(a[1], b[1]) - 1e-12 <= c[1] <= max(a[1], b[1]) + 1e-12

    o1, o2, o3, o4 = orient(p1, p2, q1), orient(p1, p2, q2), orient(q1, q2, p1), orient(q1, q2, p2)
    if o1 != o2 and o3 != o4:
        return True
    return (o1 == 0 and on(p1, p2, q1)) or (o2 == 0 and on(p1, p2, q2)) or \
        (o3 == 0 and on(q1, q2, p1)) or (o4 == 0 and on(q1, q2, p2))


def polygon_is_simple(points) -> bool:
    """Whether a closed polygon (``(n, 2)``, n >= 3, not repeating its first point) has no crossing or
    touching edges other than neighbours at their shared corner, and a non-zero area."""
    p = [tuple(map(float, q)) for q in points]
    n = len(p)
    if n < 3:
        return False
    area = 0.5 * sum(p[i][0] * p[(i + 1) % n][1] - p[(i + 1) % n][0] * p[i][1] for i in range(n))
    if abs(area) < 1e-9:
        return False
    for i in range(n):
        for j in range(i + 1, n):
            if j == i + 1 or (i == 0 and j == n - 1):
                continue  # neighbours share a corner
            if _segments_cross(p[i], p[(i + 1) % n], p[j], p[(j + 1) % n]):
                return False
    return True


CHUNK = 4096  # points taken at once against every edge of a polygon (memory: points x edges)


def point_in_polygon(x_m, y_m, polygon) -> np.ndarray:
    """Whether ground points lie inside a simple polygon (``(n, 2)``), by the even-odd rule (every edge at once)."""
    px = np.asarray(x_m, np.float64)
    py = np.asarray(y_m, np.float64)
    shape = np.broadcast_shapes(px.shape, py.shape)
    px, py = np.broadcast_to(px, shape).ravel(), np.broadcast_to(py, shape).ravel()
    poly = np.asarray(polygon, np.float64)
    (x1, y1), (x2, y2) = poly.T, np.roll(poly, -1, axis=0).T
    inside = np.zeros(px.shape, bool)
    for k in range(0, len(px), CHUNK):
        X, Y = px[k:k + CHUNK, None], py[k:k + CHUNK, None]
        crosses = (y1 > Y) != (y2 > Y)
        with np.errstate(divide="ignore", invalid="ignore"):
            xi = x1 + (Y - y1) * (x2 - x1) / (y2 - y1)
        inside[k:k + CHUNK] = np.count_nonzero(crosses & (X < xi), axis=1) % 2 == 1
    return inside.reshape(shape)


def band_polygon(path: TrackPath, from_m: float, to_m: float, half_width_m: float, step_m: float = 0.5) -> np.ndarray:
    """The ground polygon (``(N, 2)``) within ``half_width_m`` of ``path``'s centre line between two chainages: its
    left edge forwards, its right edge back, the centre line sampled at most ``step_m`` apart (ends included)."""
    s = np.linspace(from_m, to_m, max(int(np.ceil((to_m - from_m) / step_m)) + 1, 2))
    x, y, h = path.pose(s)
    nx, ny = -np.sin(h), np.cos(h)  # the left normal
    left = np.stack([x + half_width_m * nx, y + half_width_m * ny], axis=1)
    right = np.stack([x - half_width_m * nx, y - half_width_m * ny], axis=1)
    return np.concatenate([left, right[::-1]])


def body_in_polygon(path: TrackPath, chainage_m, half_width_m: float, polygon) -> np.ndarray:
    """Whether a body on ``path`` at each chainage overlaps a polygon: its centre line or either side inside."""
    x, y, h = path.pose(chainage_m)
    nx, ny = -np.sin(h), np.cos(h)
    inside = np.zeros(np.shape(x), bool)
    for off in (-half_width_m, 0.0, half_width_m):
        inside |= point_in_polygon(x + off * nx, y + off * ny, polygon)
    return inside


def segments_cross(p0, p1, polygon) -> np.ndarray:
    """For the segments from ``p0`` (2,) to each of ``p1`` (N, 2): whether each crosses an edge of ``polygon``
    (``(M, 2)``, closed; touching counts, parallel edges do not)."""
    p0 = np.asarray(p0, np.float64)
    p1 = np.asarray(p1, np.float64).reshape(-1, 2)
    poly = np.asarray(polygon, np.float64)
    a, e = poly, np.roll(poly, -1, axis=0) - poly  # each edge's start and direction
    hit = np.zeros(len(p1), bool)
    for k in range(0, len(p1), CHUNK):
        d = (p1[k:k + CHUNK] - p0)[:, None, :]
        den = d[..., 0] * e[:, 1] - d[..., 1] * e[:, 0]
        with np.errstate(divide="ignore", invalid="ignore"):
            t = ((a[:, 0] - p0[0]) * e[:, 1] - (a[:, 1] - p0[1]) * e[:, 0]) / den
            u = ((a[:, 0] - p0[0]) * d[..., 1] - (a[:, 1] - p0[1]) * d[..., 0]) / den
        hit[k:k + CHUNK] = np.any((np.abs(den) > 1e-12) & (t >= 0) & (t <= 1) & (u >= 0) & (u <= 1), axis=1)
    return hit
