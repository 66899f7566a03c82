"""Render turnout scenes by tracing every sub-pixel ray, and report exact truth.

Per ray (level frame) the nearest of: the target train's facing side (car
bodies, their window bands with rounded windows, gaps between cars), its front
and rear faces (head and tail lights), occluding walls, the tunnel's walls,
ceiling and floor (wall lamps). Then the optics (lens blur, glare bloom),
pixel integration and the sensor (``sim.sensor``).

Truth per window band (one instance per car): the instance mask and polygon,
and for every image column on the band the true upper and lower edge rows
(sub-pixel, found on the exact rays), whether both edges are visible window
edges, and the range of the ray through the column at the band's mid-height
(docs/conventions.md).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from calib.level import project_level_points, rays_level
from sim.artifacts import add_weather
from sim.rays import downsample, level_rays
from sim.rig import Rig
from sim.scene import Panel, Scene
from sim.sensor import Sensor, apply_sensor, lens_blur_supersampled

__all__ = ["RenderedFrame", "render_scene", "band_truth", "side_line"]

WINDOW_BGR = np.array([1.0, 0.97, 0.88], np.float32)  # cool fluorescent interiors
BODY_BGR = np.array([0.95, 0.95, 0.9], np.float32)
TUNNEL_BGR = np.array([0.85, 0.95, 1.0], np.float32)
LAMP_BGR = np.array([0.75, 0.95, 1.0], np.float32)
HEADLIGHT_BGR = np.array([0.95, 1.0, 1.0], np.float32)
TAIL_BGR = np.array([0.08, 0.08, 1.0], np.float32)


@dataclass
class RenderedFrame:
    image: np.ndarray  # (H, W, 3) uint8 BGR
    mask: np.ndarray  # (H, W) uint8: 0 background, k + 1 the band of car k
    instances: list  # truth per visible band (see band_truth)


def _hash01(*ints) -> np.ndarray:
    """Deterministic pseudo-random numbers in [0, 1) from integer arrays."""
    x = np.zeros(np.broadcast(*ints).shape, dtype=np.uint64)
    for i, v in enumerate(ints):
        x ^= (np.asarray(v).astype(np.int64).astype(np.uint64) + np.uint64(0x9E3779B97F4A7C15 * (i + 1) % 2**64))
        x *= np.uint64(0xBF58476D1CE4E5B9)
        x ^= x >> np.uint64(31)
    return (x >> np.uint64(11)).astype(np.float64) / float(2**53)


class _Hits:
    """Nearest-surface bookkeeping over all samples (flat arrays of N samples)."""

    def __init__(self, n: int) -> None:
        self.depth = np.full(n, np.inf, np.float32)
        self.radiance = np.zeros((n, 3), np.float32)
        self.band = np.full(n, -1, np.int16)  # car index whose window band the sample hits

    def fill(self, s: np.ndarray, radiance: np.ndarray) -> None:
        """The first, all-covering surface (the tunnel or the sky)."""
        self.depth[:] = s
        self.radiance[:] = radiance

    def take(self, idx: np.ndarray, s: np.ndarray, radiance, band=None) -> None:
        """Samples ``idx`` hit a surface at depth ``s`` with ``radiance`` ((k, 3) or (3,))."""
        closer = s < self.depth[idx]
        j = idx[closer]
        self.depth[j] = s[closer]
        self.radiance[j] = radiance[closer] if np.ndim(radiance) == 2 else radiance
        self.band[j] = -1 if band is None else band[closer]


def _between_azimuths(d: np.ndarray, p0, p1, margin_rad: float = 2e-3) -> np.ndarray:
    """Indices of rays whose azimuth lies between those of two ground points (X, Z) ahead."""
    a0, a1 = sorted((np.arctan2(p0[0], p0[1]), np.arctan2(p1[0], p1[1])))
    if a1 - a0 > 1.5 or min(p0[1], p1[1]) <= 0.5:  # wide or beside the camera: test them all
        return np.arange(len(d))
    ratio = d[:, 0] / np.maximum(d[:, 2], 1e-6)
    return np.flatnonzero((d[:, 2] > 0) & (ratio >= np.tan(a0 - margin_rad)) & (ratio <= np.tan(a1 + margin_rad)))


def _tunnel(scene: Scene, d: np.ndarray, cam_h: float, hits: _Hits) -> None:
    L = scene.lighting
    dx, dy, dz = d[:, 0], d[:, 1], d[:, 2]
    inf = np.float32(np.inf)
    with np.errstate(divide="ignore", invalid="ignore"):
        s = np.where(dy > 0, np.float32(cam_h) / dy, inf)
        s_wall = np.full_like(s, inf)
        if L.tunnel:
            s = np.minimum(s, np.where(dy < 0, np.float32(cam_h - scene.tunnel_height_m) / dy, inf))
            s_wall = np.minimum(np.where(dx < 0, np.float32(scene.tunnel_left_x_m) / dx, inf),
                                np.where(dx > 0, np.float32(scene.tunnel_right_x_m) / dx, inf))
            s = np.minimum(s, s_wall)
    finite = np.isfinite(s)
    if not L.tunnel:  # open air: a dim sky above the horizon
        s = np.where(finite, s, np.float32(1e6))
    z = s * dz
    level = np.float32(L.ambient) * (np.float32(0.75) + np.float32(0.25) * np.sin(z * np.float32(1.7)))
    if L.own_headlights:  # the camera train's own headlights light the near scene
        level = level * (1.0 + 60.0 / np.maximum(s, 3.0) ** 2)
    if not L.tunnel:  # the sky: brightest near the horizon
        sky = np.float32(L.sky) * (np.float32(0.75) + np.float32(0.25) * np.exp(np.minimum(dy, 0) * np.float32(8.0)))
        level = np.where(finite, level, sky)
    rad = level[:, None] * TUNNEL_BGR
    if L.tunnel and L.wall_lamps:
        wall = np.flatnonzero(np.isfinite(s_wall) & (s_wall <= s))
        zz, hh = z[wall], cam_h - s[wall] * dy[wall]
        k = np.round(zz / L.lamp_spacing_m)
        lamp = ((zz - k * L.lamp_spacing_m) ** 2 / 0.35**2 + (hh - 3.6) ** 2 / 0.12**2 < 1.0) & (zz > 1.0)
        rad[wall[lamp]] = 6.0 * LAMP_BGR
    hits.fill(s.astype(np.float32), rad)


def _train(scene: Scene, d: np.ndarray, cam_h: float, hits: _Hits, window_rng_seed: int, car0: int = 0) -> None:
    """Draw the cars of one straight run (``Scene.bodies``), its first car the train's car ``car0``."""
    g, L = scene.geometry, scene.lighting
    P, n = scene.side_plane()
    u = scene.track.direction
    c = np.array([scene.track.x_m, scene.track.z_m])
    dn = d[:, 0] * np.float32(n[0]) + d[:, 2] * np.float32(n[1])
    idx = np.flatnonzero(dn < 0) if scene.side_visible else np.zeros(0, np.int64)
    s = (np.float32(P @ n) / dn[idx]).astype(np.float32)
    h = cam_h - s * d[idx, 1]
    keep = (h >= g.body_bottom_above_rail_m) & (h <= g.body_top_above_rail_m)
    idx, s, h = idx[keep], s[keep], h[keep]
    a = (s * d[idx, 0] - c[0]) * u[0] + (s * d[idx, 2] - c[1]) * u[1]
    spans = scene.car_spans()
    keep = (a >= spans[-1][0]) & (a <= spans[0][1])
    idx, s, h, a = idx[keep], s[keep], h[keep], a[keep]
    car = np.full(len(idx), -1, np.int16)
    for k, (rear, front) in enumerate(spans):
        car[(a >= rear) & (a <= front)] = k
    keep = car >= 0
    idx, s, h, a, car = idx[keep], s[keep], h[keep], a[keep], car[keep]
    body_level = L.body + L.third_train_light + (0.3 / np.maximum(s, 5.0) ** 2 if L.own_headlights else 0.0)
    rad = (body_level * (0.9 + 0.1 * np.sin(a * 0.9)))[:, None] * BODY_BGR
    wb, H = g.window_bottom_above_rail_m, g.window_height_m
    starts = np.array([b0 for b0, _ in scene.band_spans()])[car]
    rel = a - starts
    band = (rel >= 0) & (rel <= g.band_length_m) & (h >= wb) & (h <= wb + H)
    band_id = np.where(band, car + car0, -1).astype(np.int16)
    j = np.clip(np.floor(rel / g.window_pitch_m), 0, g.windows_per_car - 1)
    r = g.window_corner_radius_m
    ex = np.abs(rel - (g.window_width_m / 2 + j * g.window_pitch_m)) - (g.window_width_m / 2 - r)
    ey = np.abs(h - (wb + H / 2)) - (H / 2 - r)
    glass = band & (np.hypot(np.maximum(ex, 0), np.maximum(ey, 0)) <= r) & (np.maximum(ex, ey) <= r)
    if glass.any():
        jj = j[glass].astype(int)
        var = 1.0 + L.window_variation * (2 * _hash01(window_rng_seed, car[glass], jj) - 1)
        top = (h[glass] - wb) / H  # brighter towards the ceiling lights
        inner = 0.85 + 0.15 * np.sin(rel[glass] * 7.0 + jj) * np.cos(h[glass] * 11.0)
        level = L.window * var * (0.8 + 0.35 * top) * inner
        level = level * _window_details(L, window_rng_seed, car[glass], jj, rel[glass] - (g.window_width_m / 2 + jj * g.window_pitch_m),
                                        top, g.window_width_m)
        rad[glass] = level[:, None] * WINDOW_BGR
        if L.window_reflection > 0:  # the sky and the surroundings mirrored in the glass, streaked along the car
            refl = L.window_reflection * (0.7 + 0.3 * np.sin(rel[glass] * 0.45 + 2.0 * top))
            rad[glass] += refl[:, None].astype(np.float32) * TUNNEL_BGR
    hits.take(idx, s, rad.astype(np.float32), band_id)
    _end_faces(scene, d, cam_h, hits)


def _window_details(L, seed: int, car: np.ndarray, window: np.ndarray, x_m: np.ndarray, top: np.ndarray,
                    width_m: float) -> np.ndarray:
    """A factor on the light of glass samples: dirt, blinds drawn part way, passengers' silhouettes.

    ``x_m``: across the window from its centre; ``top``: 0 at its lower edge, 1 at its upper.
    """
    f = np.ones(len(car))
    if L.glass_dirt > 0:  # blotches: smooth, fixed to the glass
        blotch = 0.5 + 0.5 * np.sin(x_m * 9.0 + window * 1.7 + car) * np.sin(top * 5.0 + window * 0.9)
        f *= 1.0 - 0.5 * L.glass_dirt * blotch
    if L.blinds > 0:  # a blind drawn down to ``depth`` of the window from its top: cloth, lit from behind
        drawn = _hash01(seed, car, window, 7) < L.blinds
        depth = 0.2 + 0.5 * _hash01(seed, car, window, 8)
        f = np.where(drawn & (top > 1.0 - depth), f * 0.45, f)
    if L.passengers > 0:  # a standing passenger: shoulders from the window's foot, a head above
        there = _hash01(seed, car, window, 9) < L.passengers
        cx = (_hash01(seed, car, window, 10) - 0.5) * 0.5 * width_m
        head = ((x_m - cx) / 0.11) ** 2 + ((top - 0.62) / 0.16) ** 2 < 1.0
        body = (np.abs(x_m - cx) < 0.24) & (top < 0.45)
        f = np.where(there & (head | body), f * 0.12, f)
    return f


def _panels(scene: Scene, grid: np.ndarray, rig: Rig, ss: int, hits: _Hits) -> None:
    """Draw the scene's self-lit panels (``sim.scene.Panel``), each on the samples its image box holds.

    A panel long in depth (a light strip, a platform edge) is drawn in pieces of growing depth, so each
    piece's box in the image stays tight (the whole strip's box would hold half the frame).
    """
    cam_h = rig.height_above_rail_m
    for p in scene.panels:
        (a0, a1), (b0, b1) = sorted(p.a_m), sorted(p.b_m)
        for z0, z1 in _depth_pieces(p):
            corners = _panel_points(p, cam_h, z0, z1)
            if corners is None:
                continue
            box = _image_box(rig, corners, ss, grid.shape[:2])
            if box is None:
                continue
            (r0, r1), (c0, c1) = box
            d = grid[r0:r1, c0:c1].reshape(-1, 3)
            idx = (np.arange(r0, r1)[:, None] * grid.shape[1] + np.arange(c0, c1)[None, :]).ravel()
            with np.errstate(divide="ignore", invalid="ignore"):
                if p.plane == "x":
                    s = np.float32(p.at_m) / d[:, 0]
                    a, b, z = s * d[:, 2], cam_h - s * d[:, 1], s * d[:, 2]
                elif p.plane == "h":
                    s = np.float32(cam_h - p.at_m) / d[:, 1]
                    a, b = s * d[:, 0], s * d[:, 2]
                    z = b
                else:
                    s = np.float32(p.at_m) / d[:, 2]
                    a, b = s * d[:, 0], cam_h - s * d[:, 1]
                    z = np.full(len(s), p.at_m, np.float32)
            on = np.flatnonzero(np.isfinite(s) & (s > 0) & (a >= a0) & (a <= a1) & (b >= b0) & (b <= b1)
                                & (z >= z0) & (z <= z1))
            if len(on) == 0:
                continue
            level = np.full(len(on), p.radiance, np.float32)
            if p.cells != (1, 1) or p.fill < 1.0:
                fa = (a[on] - a0) / (a1 - a0) * p.cells[0]
                fb = (b[on] - b0) / (b1 - b0) * p.cells[1]
                half = p.fill / 2
                lit = (np.abs(fa - np.floor(fa) - 0.5) <= half) & (np.abs(fb - np.floor(fb) - 0.5) <= half)
                level = np.where(lit, level, np.float32(p.radiance * p.frame))
            hits.take(idx[on], s[on].astype(np.float32), level[:, None] * np.asarray(p.colour, np.float32))


def _depth_pieces(p: Panel, near_m: float = 0.5, growth: float = 1.35) -> list[tuple[float, float]]:
    """Depth (Z) intervals to draw a panel in: one for a panel facing the camera, else growing pieces."""
    if p.plane == "z":
        return [(p.at_m, p.at_m)]
    z0, z1 = sorted(p.a_m if p.plane == "x" else p.b_m)
    z0 = max(z0, near_m)
    out = []
    while z0 < z1:
        nxt = min(max(z0 * growth, z0 + 1.0), z1)
        out.append((z0, nxt))
        z0 = nxt
    return out


def _image_box(rig: Rig, pts: np.ndarray, ss: int, shape) -> tuple[tuple[int, int], tuple[int, int]] | None:
    """(rows, columns) of the sample grid that the projections of ``pts`` span (2 samples' margin), or None."""
    q = project_level_points(rig.camera, pts, rig.pitch_rad, rig.roll_rad)
    q = q[np.all(np.isfinite(q), axis=1)]
    if len(q) == 0:
        return None
    (u0, v0), (u1, v1) = (q.min(0) + 0.5) * ss - 2, (q.max(0) + 0.5) * ss + 2
    c0, c1 = int(np.clip(np.floor(u0), 0, shape[1])), int(np.clip(np.ceil(u1), 0, shape[1]))
    r0, r1 = int(np.clip(np.floor(v0), 0, shape[0])), int(np.clip(np.ceil(v1), 0, shape[0]))
    return ((r0, r1), (c0, c1)) if c1 > c0 and r1 > r0 else None


def _panel_points(p: Panel, cam_h: float, z0: float, z1: float) -> np.ndarray | None:
    """Level-frame points outlining a panel's piece between depths ``z0`` and ``z1`` (corners, edge points)."""
    (a0, a1), (b0, b1) = sorted(p.a_m), sorted(p.b_m)
    t = np.linspace(0.0, 1.0, 5)
    if p.plane == "x":  # a: Z, b: height
        aa, bb = np.meshgrid(z0 + t * (z1 - z0), b0 + t * (b1 - b0))
        return np.stack([np.full(aa.size, p.at_m), cam_h - bb.ravel(), aa.ravel()], -1)
    if p.plane == "h":  # a: X, b: Z
        aa, bb = np.meshgrid(a0 + t * (a1 - a0), z0 + t * (z1 - z0))
        return np.stack([aa.ravel(), np.full(aa.size, cam_h - p.at_m), bb.ravel()], -1)
    if p.at_m <= 0.5:  # a: X, b: height, at Z: behind or beside the camera
        return None
    aa, bb = np.meshgrid(a0 + t * (a1 - a0), b0 + t * (b1 - b0))
    return np.stack([aa.ravel(), cam_h - bb.ravel(), np.full(aa.size, p.at_m)], -1)


def _end_faces(scene: Scene, d: np.ndarray, cam_h: float, hits: _Hits) -> None:
    """Front and rear faces, with head and tail lights, where the camera can see them."""
    g, L = scene.geometry, scene.lighting
    u = scene.track.direction
    c = np.array([scene.track.x_m, scene.track.z_m])
    a_cam = -(c @ u)
    spans = scene.car_spans()
    faces = []
    if a_cam > spans[0][1]:
        faces.append((spans[0][1], L.headlights, HEADLIGHT_BGR, 40.0))
    if a_cam < spans[-1][0]:
        faces.append((spans[-1][0], L.tail_lights, TAIL_BGR, 8.0))
    n_perp = np.array([u[1], -u[0]])
    for a_face, lit, colour, power in faces:
        mid = c + u * a_face
        cand = _between_azimuths(d, mid - n_perp * g.body_width_m / 2, mid + n_perp * g.body_width_m / 2)
        du = d[cand, 0] * np.float32(u[0]) + d[cand, 2] * np.float32(u[1])
        num = np.float32(mid @ u)
        keep = np.flatnonzero(du * np.sign(num) > 0)
        idx = cand[keep]
        s = (num / du[keep]).astype(np.float32)
        lat = (s * d[idx, 0] - c[0]) * n_perp[0] + (s * d[idx, 2] - c[1]) * n_perp[1]
        h = cam_h - s * d[idx, 1]
        face = (np.abs(lat) <= g.body_width_m / 2) & (h >= g.body_bottom_above_rail_m) & (h <= g.body_top_above_rail_m)
        idx, s, lat, h = idx[face], s[face], lat[face], h[face]
        rad = np.repeat((L.body * 0.8 * BODY_BGR)[None].astype(np.float32), len(idx), axis=0)
        if lit:
            for side in (-0.95, 0.95):
                rad[((lat - side) / 0.17) ** 2 + ((h - 1.45) / 0.13) ** 2 < 1.0] = power * colour
        hits.take(idx, s, rad)


def _occluders(scene: Scene, d: np.ndarray, cam_h: float, hits: _Hits | None) -> np.ndarray:
    """Draw occluding walls (when ``hits`` is given); their nearest depth per sample (inf where none)."""
    depth = np.full(len(d), np.inf, np.float32)
    for o in scene.occluders:
        p0 = np.array([o.x0_m, o.z0_m])
        e = np.array([o.x1_m - o.x0_m, o.z1_m - o.z0_m])
        # s * d_xz = p0 + t e, a 2x2 solve per ray
        cand = _between_azimuths(d, (o.x0_m, o.z0_m), (o.x1_m, o.z1_m))  # only these can meet it
        dc = d[cand]
        det = dc[:, 2] * e[0] - dc[:, 0] * e[1]
        with np.errstate(divide="ignore", invalid="ignore"):
            s = (p0[1] * e[0] - p0[0] * e[1]) / det
            t = (dc[:, 0] * p0[1] - dc[:, 2] * p0[0]) / det
        h = cam_h - s * dc[:, 1]
        sel = np.flatnonzero((s > 0) & (t >= 0) & (t <= 1) & (h >= -0.5) & (h <= o.height_m))
        idx = cand[sel]
        if hits is not None:
            hits.take(idx, s[sel].astype(np.float32), np.float32(o.radiance) * TUNNEL_BGR)
        depth[idx] = np.minimum(depth[idx], s[sel])
    return depth


def _bloom(radiance: np.ndarray, ss: int) -> np.ndarray:
    """Glare: light above saturation spreads into a halo (scattering in the lens)."""
    excess = np.clip(radiance - 1.0, 0.0, 200.0)
    if not excess.any():
        return radiance
    small = cv2.resize(excess, (excess.shape[1] // (4 * ss), excess.shape[0] // (4 * ss)), interpolation=cv2.INTER_AREA)
    halo = 0.03 * cv2.GaussianBlur(small, (0, 0), 3.0) + 0.006 * cv2.GaussianBlur(small, (0, 0), 18.0)
    halo = cv2.resize(halo, (excess.shape[1], excess.shape[0]), interpolation=cv2.INTER_LINEAR)
    return radiance + halo


def render_scene(rig: Rig, scene: Scene, rng: np.random.Generator, *, ss: int = 2,
                 sensor: Sensor | None = None) -> RenderedFrame:
    """Render one frame and its truth."""
    grid = level_rays(rig.camera, ss, rig.pitch_rad, rig.roll_rad)
    shape = grid.shape[:2]
    d = grid.reshape(-1, 3)
    cam_h = rig.height_above_rail_m
    hits = _Hits(len(d))
    # The tunnel is dark and smooth: trace it once per pixel, not per sample, and
    # share that among the pixel's samples (the band and everything in front of
    # it are traced per sample).
    coarse = grid[ss // 2::ss, ss // 2::ss].reshape(-1, 3)
    bg = _Hits(len(coarse))
    _tunnel(scene, coarse, cam_h, bg)
    h_px, w_px = shape[0] // ss, shape[1] // ss
    hits.fill(np.repeat(np.repeat(bg.depth.reshape(h_px, w_px), ss, 0), ss, 1).ravel(),
              np.repeat(np.repeat(bg.radiance.reshape(h_px, w_px, 3), ss, 0), ss, 1).reshape(-1, 3))
    if scene.has_train:
        for k, body in scene.bodies():
            _train(body, d, cam_h, hits, body.seed, car0=k)
    _occluders(scene, d, cam_h, hits)
    _panels(scene, grid, rig, ss, hits)
    sensor = sensor or Sensor()
    radiance = _bloom(hits.radiance.reshape(shape + (3,)), ss)
    radiance = downsample(lens_blur_supersampled(radiance, sensor.lens_psf_sigma_px, ss), ss)
    if scene.weather is not None:
        radiance = add_weather(radiance, scene.weather, np.random.default_rng(scene.seed + 17))
    s = Sensor(**{**sensor.__dict__, "exposure": sensor.exposure * scene.lighting.exposure})
    image = apply_sensor(radiance, s, rng)
    mask = np.zeros(image.shape[:2], np.uint8)
    instances = []
    if scene.has_train and any(body.side_visible for _, body in scene.bodies()):
        for k in range(scene.n_cars):
            frac = downsample((hits.band == k).reshape(shape).astype(np.float32), ss)
            mask[frac >= 0.5] = k + 1
        instances = band_truth(rig, scene, mask)
    return RenderedFrame(image=image, mask=mask, instances=instances)


# ------------------------------------------------------------------ truth


def side_line(scene: Scene) -> dict:
    """The target's side in the level frame: its point nearest the camera and its heading."""
    P, n = scene.side_plane()
    nearest = n * (P @ n)  # the foot of the perpendicular from the camera
    heading = (scene.track.heading_deg + 90.0) % 180.0 - 90.0  # a line's heading, in (-90, 90]
    return {"x_m": float(nearest[0]), "z_m": float(nearest[1]), "heading_deg": float(heading)}


def _rays(rig: Rig, q_px: np.ndarray) -> np.ndarray:
    return rays_level(rig.camera, q_px, rig.pitch_rad, rig.roll_rad)


def _side_hits(rig: Rig, scene: Scene, v: np.ndarray):
    """Range, along-track coordinate, height above rail and depth of level-frame rays ``v`` meeting the side."""
    P, n = scene.side_plane()
    u = scene.track.direction
    c = np.array([scene.track.x_m, scene.track.z_m])
    dn = v[..., 0] * n[0] + v[..., 2] * n[1]
    with np.errstate(divide="ignore", invalid="ignore"):
        s = np.where(dn < 0, (P @ n) / dn, np.nan)
    px, pz = s * v[..., 0], s * v[..., 2]
    a = (px - c[0]) * u[0] + (pz - c[1]) * u[1]
    h = rig.height_above_rail_m - s * v[..., 1]
    return np.hypot(px, pz), a, h, s


def _edge_rows(rig: Rig, scene: Scene, us: np.ndarray, height_m: float, iterations: int = 48) -> np.ndarray:
    """Row v (sub-pixel) where the ray through (u, v) meets the side at ``height_m``; NaN if never."""
    H = rig.camera.image_size_px[1]
    lo = np.full(us.shape, -0.5 * H)
    hi = np.full(us.shape, 1.5 * H)
    for _ in range(iterations):
        mid = (lo + hi) / 2
        _, _, h, _ = _side_hits(rig, scene, _rays(rig, np.stack([us, mid], -1)))
        above = np.isfinite(h) & (h > height_m)  # still above the edge: go down the image
        lo = np.where(above, mid, lo)
        hi = np.where(above, hi, mid)
    v = (lo + hi) / 2
    _, _, h, _ = _side_hits(rig, scene, _rays(rig, np.stack([us, v], -1)))
    return np.where(np.abs(h - height_m) < 1e-6, v, np.nan)


def _occluded(rig: Rig, scene: Scene, v: np.ndarray, s_side: np.ndarray) -> np.ndarray:
    """Whether an occluder stands in front of the side along rays ``v`` (..., 3)."""
    if not scene.occluders:
        return np.zeros(v.shape[:-1], bool)
    depth = _occluders(scene, v.reshape(-1, 3), rig.height_above_rail_m, None).reshape(v.shape[:-1])
    return depth < s_side


def _seen_in_mask(mask: np.ndarray, mask_id: int, us: np.ndarray, v_top: np.ndarray, v_bot: np.ndarray) -> np.ndarray:
    """Whether the rendered mask shows the band just inside both its edges on each column."""
    H = mask.shape[0]
    seen = np.zeros(len(us), bool)
    ok = np.isfinite(v_top) & np.isfinite(v_bot)
    u = us[ok].astype(int)
    rows_t = np.clip(np.ceil(v_top[ok]).astype(int) + 1, 0, H - 1)
    rows_b = np.clip(np.floor(v_bot[ok]).astype(int) - 1, 0, H - 1)
    seen[ok] = (mask[rows_t, u] == mask_id) & (mask[rows_b, u] == mask_id)
    return seen


def band_truth(rig: Rig, scene: Scene, mask: np.ndarray) -> list[dict]:
    """Truth of every car band with at least one column in view (car by car where the cars have their own
    lines: ``Scene.bodies``)."""
    out = []
    for k0, body in scene.bodies():
        if body.side_visible:
            out += _run_truth(rig, body, mask, k0)
    return out


def _run_truth(rig: Rig, scene: Scene, mask: np.ndarray, k0: int) -> list[dict]:
    """``band_truth`` of one straight run of cars, its first car the train's car ``k0``."""
    W, H = rig.camera.image_size_px
    g = scene.geometry
    us = np.arange(W, dtype=np.float64)
    top_h, bottom_h = g.window_bottom_above_rail_m + g.window_height_m, g.window_bottom_above_rail_m
    v_top = _edge_rows(rig, scene, us, top_h)
    v_bot = _edge_rows(rig, scene, us, bottom_h)
    v_mid = (v_top + v_bot) / 2
    ok = np.isfinite(v_mid)
    rays_mid, rays_top, rays_bot = (_rays(rig, np.stack([us, np.where(ok, v, 0.0)], -1)) for v in (v_mid, v_top, v_bot))
    rng_m, a_mid, _, _ = _side_hits(rig, scene, rays_mid)
    _, a_top, _, s_top = _side_hits(rig, scene, rays_top)
    _, a_bot, _, s_bot = _side_hits(rig, scene, rays_bot)
    occ = _occluded(rig, scene, rays_top, s_top) | _occluded(rig, scene, rays_bot, s_bot)
    inside = ok & (v_top >= -0.5) & (v_bot <= H - 0.5)
    out = []
    for k, (b0, b1) in enumerate(scene.band_spans(), start=k0):
        on = ok & (a_mid >= b0) & (a_mid <= b1)
        if not on.any():
            continue
        edges_ok = inside & ~occ & (a_top >= b0) & (a_top <= b1) & (a_bot >= b0) & (a_bot <= b1)
        # and seen: the train's own body can hide another car's side (the mask is depth-tested)
        edges_ok &= _seen_in_mask(mask, k + 1, us, v_top, v_bot)
        cols = [{"u": float(u), "v_top": float(t), "v_bottom": float(b), "range_m": float(r),
                 "edges_visible": bool(e)}
                for u, t, b, r, e in zip(us[on], v_top[on], v_bot[on], rng_m[on], edges_ok[on])]
        m = (mask == k + 1).astype(np.uint8)
        contours, _ = cv2.findContours(m, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
        polys = [c.reshape(-1, 2).tolist() for c in sorted(contours, key=cv2.contourArea, reverse=True) if len(c) >= 3]
        if not polys:
            continue  # band too thin to own a pixel
        clipped = not bool(edges_ok[on].all()) or a_mid[on].min() > b0 + 0.05 or a_mid[on].max() < b1 - 0.05
        out.append({"car": k, "mask_id": k + 1, "polygon": polys[0], "polygons": polys, "clipped": clipped,
                    "pixels": int(m.sum()), "columns": cols, "side_line": side_line(scene),
                    "range_m_median": float(np.median(rng_m[on]))})
    return [i for i in out if i["pixels"] > 0]
