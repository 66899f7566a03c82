"""Turnout scenes as data: the target train, its track, the tunnel, the lights.

Geometry lives in the level frame of the camera (X right, Y down, Z forward,
origin at the optical centre); heights are above the rail top, which lies at
Y = camera height. A track is a straight line in the ground plane through
``(x_m, z_m)`` with heading ``heading_deg`` from the Z axis, positive towards +X
(a 1:9 turnout diverges at atan(1/9) = 6.34 deg). The target train's side that
faces the camera is the vertical plane half a body width from its track.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from calib.config.schema import RollingStock

__all__ = ["TrainGeometry", "Track", "Lighting", "Occluder", "Panel", "Weather", "Scene", "train_geometry_from_stock"]


@dataclass(frozen=True)
class TrainGeometry:
    """What the renderer needs of a rolling stock (defaults: a typical metro car)."""

    window_height_m: float
    windows_per_car: int = 9
    window_bottom_above_rail_m: float = 1.85
    window_width_m: float = 1.2
    window_pitch_m: float = 2.1
    window_corner_radius_m: float = 0.12
    car_length_m: float = 22.0
    car_gap_m: float = 0.8  # between the bodies of coupled cars
    body_width_m: float = 3.1
    body_bottom_above_rail_m: float = 1.05
    body_top_above_rail_m: float = 3.75

    @property
    def band_length_m(self) -> float:
        """From the first window's outer edge to the last's."""
        return (self.windows_per_car - 1) * self.window_pitch_m + self.window_width_m


def train_geometry_from_stock(stock: RollingStock) -> TrainGeometry:
    """Window geometry from the catalogue; what it leaves out takes typical values."""
    g = TrainGeometry(window_height_m=stock.window_height_m, windows_per_car=stock.windows_per_car)
    kw = {}
    for name in ("window_bottom_above_rail_m", "window_width_m", "window_pitch_m", "window_corner_radius_m",
                 "car_length_m"):
        v = getattr(stock, name)
        if v is not None:
            kw[name] = v
    g = replace(g, **kw)
    if g.band_length_m > g.car_length_m - 0.4:
        g = replace(g, window_pitch_m=(g.car_length_m - 1.0 - g.window_width_m) / max(g.windows_per_car - 1, 1))
    return g


@dataclass(frozen=True)
class Track:
    x_m: float
    z_m: float
    heading_deg: float = 0.0

    @property
    def direction(self) -> np.ndarray:
        h = np.radians(self.heading_deg)
        return np.array([np.sin(h), np.cos(h)])  # (X, Z)


@dataclass(frozen=True)
class Lighting:
    """Radiance levels (1.0 saturates the sensor at exposure 1)."""

    window: float = 0.7  # lit interior, mean
    window_variation: float = 0.2  # relative, from window to window
    body: float = 0.004  # the car body's side
    ambient: float = 0.0015  # tunnel walls and ground
    tunnel: bool = True
    wall_lamps: bool = True
    lamp_spacing_m: float = 18.0
    headlights: bool = False  # the target's headlights, facing the camera
    tail_lights: bool = False
    third_train_light: float = 0.0  # extra light on the target's body from a third train
    own_headlights: bool = True  # the camera train's headlights light the near scene
    exposure: float = 1.0  # drops when headlights glare
    sky: float = 0.004  # open air: the sky's radiance (night 0.004; daylight about 0.6-1.0)
    # the band itself: what real windows do besides glowing evenly
    window_reflection: float = 0.0  # the sky and surroundings mirrored in the glass (daylight), added
    glass_dirt: float = 0.0  # tinted or dirty glass: 0 clean, 1 blotches that halve the light
    blinds: float = 0.0  # share of windows with a blind drawn part way down (an edge inside the window)
    passengers: float = 0.0  # share of windows with a standing passenger's dark silhouette


@dataclass(frozen=True)
class Occluder:
    """A vertical wall segment from (x0, z0) to (x1, z1), from the rail up to height_m."""

    x0_m: float
    z0_m: float
    x1_m: float
    z1_m: float
    height_m: float = 6.0
    radiance: float = 0.02


@dataclass(frozen=True)
class Panel:
    """A flat, axis-aligned, self-lit rectangle: a light strip, a sign, a platform edge, a building's face.

    ``plane``: "x" (a wall parallel to the track, at X = ``at_m``; spans Z ``a``, height ``b``), "h" (a
    ceiling, floor or platform top at height ``at_m`` above the rail; spans X ``a``, Z ``b``), or "z" (facing
    the camera at Z = ``at_m``; spans X ``a``, height ``b``). ``cells`` (na, nb) divide it into a grid of lit
    rectangles ``fill`` of each cell's size (window-like panels, building windows); outside them the
    panel shows ``frame`` times its radiance.
    """

    plane: str
    at_m: float
    a_m: tuple[float, float]
    b_m: tuple[float, float]
    radiance: float
    colour: tuple[float, float, float] = (0.9, 0.95, 1.0)  # BGR
    cells: tuple[int, int] = (1, 1)
    fill: float = 1.0
    frame: float = 0.1
    kind: str = "panel"  # what it stands for (truth and docs only)


@dataclass(frozen=True)
class Weather:
    """Image-space streaks of rain or flakes of snow lit by the scene's lights, and lens flare."""

    rain: float = 0.0  # streaks per 1000 pixels of the frame
    snow: float = 0.0  # flakes per 1000 pixels
    flare: float = 0.0  # strength of the ghosts bright lights throw across the frame (0: none)


@dataclass(frozen=True)
class Scene:
    """One frame's world: zero or one target train, its track, lights, occluders."""

    geometry: TrainGeometry | None
    track: Track | None = None
    front_m: float = 0.0  # along-track coordinate of the train's front end (its track direction)
    n_cars: int = 3
    lighting: Lighting = field(default_factory=Lighting)
    occluders: tuple[Occluder, ...] = ()
    tunnel_left_x_m: float = -2.2
    tunnel_right_x_m: float = 7.5
    tunnel_height_m: float = 5.2
    seed: int = 0  # fixes the per-window brightness and texture
    panels: tuple[Panel, ...] = ()  # clutter: lights, signs, platform edges, buildings (sim.clutter)
    weather: Weather | None = None
    # each car's own straight line, car 0 first, its front end at the line's point (a train on a curve drawn
    # as chords); empty: every car on ``track``, ``front_m`` along it
    car_tracks: tuple[Track, ...] = ()

    def __post_init__(self) -> None:
        if self.car_tracks and len(self.car_tracks) != self.n_cars:
            raise ValueError(f"car_tracks: {len(self.car_tracks)} lines for {self.n_cars} cars")

    def bodies(self) -> list[tuple[int, Scene]]:
        """``(first car's index, scene)`` of each straight run of cars: this scene itself, or (``car_tracks``)
        one single-car scene per car, the train's headlights on its first car and tail lights on its last,
        each car's windows its own."""
        if not self.car_tracks:
            return [(0, self)]
        L, n = self.lighting, self.n_cars
        return [(k, replace(self, track=t, front_m=0.0, n_cars=1, car_tracks=(), seed=self.seed + 7919 * k,
                            lighting=replace(L, headlights=L.headlights and k == 0, tail_lights=L.tail_lights and k == n - 1)))
                for k, t in enumerate(self.car_tracks)]

    @property
    def cluttered(self) -> bool:
        return bool(self.panels) or self.weather is not None

    def uncluttered(self) -> Scene:
        """The same trains, lights and occluders without the clutter: a cluttered frame's twin."""
        return replace(self, panels=(), weather=None)

    @property
    def has_train(self) -> bool:
        return self.geometry is not None and self.track is not None and self.n_cars > 0

    def side_plane(self) -> tuple[np.ndarray, np.ndarray]:
        """Point (X, Z) on the facing side and its unit normal towards the camera (both (2,))."""
        u = self.track.direction
        n = np.array([u[1], -u[0]])
        c = np.array([self.track.x_m, self.track.z_m])
        if c @ n > 0:  # make n point from the track towards the camera (the origin)
            n = -n
        return c + n * self.geometry.body_width_m / 2, n

    @property
    def side_visible(self) -> bool:
        """False when the camera stands within the train's body width of its track (head-on)."""
        P, n = self.side_plane()
        return bool(P @ n < 0)

    def car_spans(self) -> list[tuple[float, float]]:
        """Along-track [rear, front] of each car body, car 0 at the front."""
        g = self.geometry
        out = []
        for i in range(self.n_cars):
            front = self.front_m - i * (g.car_length_m + g.car_gap_m)
            out.append((front - g.car_length_m, front))
        return out

    def band_spans(self) -> list[tuple[float, float]]:
        """Along-track [start, end] of each car's window band."""
        g = self.geometry
        out = []
        for rear, front in self.car_spans():
            mid = (rear + front) / 2
            out.append((mid - g.band_length_m / 2, mid + g.band_length_m / 2))
        return out
