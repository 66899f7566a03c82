"""Clutter: what a cab camera sees in a turnout area besides the target's window band.

Random, seeded sets of self-lit panels (``sim.scene.Panel``) and the weather, in
the camera's level frame (X right, Z forward; heights above the rail):

- ``station``: a ceiling with light strips or rows of luminaires, a platform
  (its top, its face, a lit edge line), platform screen doors with a lit
  header (a row of door-wide lit rectangles at about window height), lit
  advertising panels on the walls (some with window-like rectangles), signs
  hung from the ceiling, signals;
- ``tunnel``: lit panels on the walls at window height (some window-like),
  light lines at a platform edge, lamps at odd heights, signals, signs;
- ``open_air``: building faces with grids of windows (darker or lighter than
  the face), far buildings facing the camera, signals, catenary poles (they
  occlude, as pillars do), a daylight sky (``sim.presets`` sets the light).

``weather``: rain or snow streaks and lens flare, each with some probability.
The target's side is at lateral ``side`` (+1 right, -1 left); platforms and
walls stand beside our track and beyond the target's nominal one (4 m); a
target drawn nearer or farther may overlap an island platform's edge (its
body then hides it).
"""

from __future__ import annotations

import numpy as np

from sim.scene import Occluder, Panel, Weather

__all__ = ["station", "tunnel", "open_air", "weather", "KINDS", "STATION_HALF_WIDTH_M"]

KINDS = ("light_strip", "luminaire", "platform_top", "platform_face", "platform_edge", "door_header", "advert",
         "sign", "signal", "wall_lamp", "facade")
STRIP_BGR = (1.0, 0.97, 0.9)
EDGE_BGR = (0.25, 0.85, 0.95)  # yellow safety line
SIGNAL_BGR = {"red": (0.1, 0.15, 1.0), "green": (0.6, 1.0, 0.3), "amber": (0.1, 0.7, 1.0), "white": (0.95, 1.0, 1.0)}
Z_FAR_M = 160.0
ON_WALL_M = 0.02  # a panel on a wall stands this far out of it (in front of the wall's surface)
STATION_HALF_WIDTH_M = 12.0  # a station hall's walls, left and right of the camera


def _u(rng, a, b) -> float:
    return float(rng.uniform(a, b))


def _ceiling(rng, ceiling_m: float, x_range) -> list[Panel]:
    out = []
    for x in rng.uniform(*x_range, size=int(rng.integers(2, 5))):
        w = _u(rng, 0.1, 0.3)
        level = _u(rng, 2.0, 10.0)
        if rng.uniform() < 0.4:  # one continuous strip
            out.append(Panel("h", ceiling_m, (x - w / 2, x + w / 2), (1.0, Z_FAR_M), level, STRIP_BGR, kind="light_strip"))
        else:  # a row of luminaires: one panel of lit cells along Z
            period, length = _u(rng, 2.5, 6.0), _u(rng, 1.2, 1.6)
            n = int((Z_FAR_M - 1.0) / period)
            out.append(Panel("h", ceiling_m, (x - w / 2, x + w / 2), (1.0, 1.0 + n * period), level, STRIP_BGR,
                             cells=(1, n), fill=min(length / period, 0.9), frame=0.02, kind="luminaire"))
    return out


def _platform(rng, edge_x: float, outward: float, top_m: float, screen_doors: bool) -> list[Panel]:
    """A platform whose edge is at lateral ``edge_x``, extending ``outward`` (+1 / -1) from it."""
    far = edge_x + outward * 8.0
    span = tuple(sorted((edge_x, far)))
    line = tuple(sorted((edge_x + outward * 0.15, edge_x + outward * _u(rng, 0.25, 0.4))))
    out = [Panel("h", top_m, span, (1.0, Z_FAR_M), _u(rng, 0.03, 0.12), (0.8, 0.85, 0.9), kind="platform_top"),
           Panel("x", edge_x, (1.0, Z_FAR_M), (0.0, top_m), _u(rng, 0.005, 0.02), (0.8, 0.85, 0.9), kind="platform_face"),
           Panel("h", top_m + 0.003, line, (1.0, Z_FAR_M), _u(rng, 0.2, 1.5), EDGE_BGR, kind="platform_edge")]
    if screen_doors:  # a lit header over the doors: door-wide lit rectangles at about window height
        door, gap = _u(rng, 1.8, 2.2), _u(rng, 0.3, 0.6)
        n = int((Z_FAR_M - 2.0) / (door + gap))
        bottom = top_m + _u(rng, 1.1, 1.5)
        out.append(Panel("x", edge_x + outward * 0.1, (2.0, 2.0 + n * (door + gap)), (bottom, bottom + _u(rng, 0.2, 0.4)),
                         _u(rng, 0.4, 2.0), STRIP_BGR, cells=(n, 1), fill=door / (door + gap), frame=0.05, kind="door_header"))
    return out


def _adverts(rng, wall_x: float, n: int, bottom_range=(1.0, 2.4)) -> list[Panel]:
    out = []
    for _ in range(n):
        z0, length = _u(rng, 4.0, 130.0), _u(rng, 1.5, 4.5)
        bottom, height = _u(rng, *bottom_range), _u(rng, 0.5, 1.6)
        cells, fill = ((int(rng.integers(2, 7)), int(rng.integers(1, 3))), _u(rng, 0.55, 0.85)) if rng.uniform() < 0.5 else ((1, 1), 1.0)
        out.append(Panel("x", wall_x, (z0, z0 + length), (bottom, bottom + height), _u(rng, 0.2, 2.0),
                         tuple(float(c) for c in rng.uniform(0.6, 1.0, 3)), cells=cells, fill=fill, frame=0.15, kind="advert"))
    return out


def _signs(rng, x_range, height_range, n: int) -> list[Panel]:
    out = []
    for _ in range(n):
        z, x, w, h = _u(rng, 8.0, 90.0), _u(rng, *x_range), _u(rng, 1.0, 2.5), _u(rng, 0.25, 0.5)
        b = _u(rng, *height_range)
        out.append(Panel("z", z, (x, x + w), (b, b + h), _u(rng, 0.5, 3.0), (0.9, 0.9, 0.95),
                         cells=(int(rng.integers(4, 12)), 2), fill=_u(rng, 0.4, 0.7), frame=0.3, kind="sign"))
    return out


def _signals(rng, n: int) -> list[Panel]:
    out = []
    for _ in range(n):
        x = float(rng.choice([-1.0, 1.0])) * _u(rng, 1.9, 2.6)
        z, h, r = _u(rng, 12.0, 150.0), _u(rng, 2.5, 4.5), _u(rng, 0.08, 0.15)
        colour = SIGNAL_BGR[str(rng.choice(list(SIGNAL_BGR)))]
        out.append(Panel("z", z, (x - r, x + r), (h - r, h + r), _u(rng, 3.0, 12.0), colour, kind="signal"))
    return out


def _wall_lamps(rng, wall_x: float, n: int) -> list[Panel]:
    out = []
    for _ in range(n):
        z, h = _u(rng, 5.0, 150.0), _u(rng, 0.4, 4.5)
        out.append(Panel("x", wall_x, (z, z + _u(rng, 0.2, 0.8)), (h, h + _u(rng, 0.1, 0.3)), _u(rng, 2.0, 8.0),
                         STRIP_BGR, kind="wall_lamp"))
    return out


def station(rng: np.random.Generator, side: float, ceiling_m: float | None = None) -> tuple[Panel, ...]:
    """A station around our track and the target's (its track at lateral ``side`` * 4 m)."""
    ceiling_m = ceiling_m if ceiling_m is not None else _u(rng, 4.6, 5.6)
    top = _u(rng, 1.0, 1.15)
    panels = _ceiling(rng, ceiling_m, (-4.0, 9.0) if side > 0 else (-9.0, 4.0))
    # our platform on the side away from the target; perhaps an island platform beyond the target's track
    panels += _platform(rng, -side * 1.65, -side, top, screen_doors=rng.uniform() < 0.6)
    if rng.uniform() < 0.5:
        panels += _platform(rng, side * (4.0 + 1.65), side, top, screen_doors=rng.uniform() < 0.4)
    panels += _adverts(rng, side * _u(rng, 7.5, STATION_HALF_WIDTH_M - ON_WALL_M), int(rng.integers(2, 8)))
    panels += _adverts(rng, -side * _u(rng, 6.0, STATION_HALF_WIDTH_M - ON_WALL_M), int(rng.integers(0, 5)))
    panels += _signs(rng, (-3.0, 6.0) if side > 0 else (-6.0, 3.0), (ceiling_m - 1.3, ceiling_m - 0.6), int(rng.integers(1, 5)))
    panels += _signals(rng, int(rng.integers(0, 4)))
    return tuple(panels)


def tunnel(rng: np.random.Generator, left_wall_m: float = -2.2, right_wall_m: float = 7.5) -> tuple[Panel, ...]:
    """Lit panels on the tunnel's walls at window height, platform-edge light lines, lamps, signals, signs."""
    left_wall_m, right_wall_m = left_wall_m + ON_WALL_M, right_wall_m - ON_WALL_M  # on the walls, not in them
    panels = _adverts(rng, right_wall_m, int(rng.integers(2, 8)), bottom_range=(1.4, 2.3))
    panels += _adverts(rng, left_wall_m, int(rng.integers(1, 6)), bottom_range=(1.4, 2.3))
    if rng.uniform() < 0.6:  # a lit line along a platform's edge, or a walkway's
        x = float(rng.choice([left_wall_m + 0.4, right_wall_m - 0.6]))
        h = _u(rng, 0.6, 1.2)
        panels.append(Panel("h", h, (x - 0.06, x + 0.06), (1.0, Z_FAR_M), _u(rng, 0.5, 3.0), EDGE_BGR, kind="platform_edge"))
    panels += _wall_lamps(rng, float(rng.choice([left_wall_m, right_wall_m])), int(rng.integers(0, 8)))
    panels += _signals(rng, int(rng.integers(0, 4)))
    panels += _signs(rng, (-1.5, 5.0), (3.6, 4.6), int(rng.integers(0, 3)))
    return tuple(panels)


def open_air(rng: np.random.Generator, side: float, sky: float) -> tuple[tuple[Panel, ...], tuple[Occluder, ...]]:
    """Buildings, signals and catenary poles by day (``sky``: the sky's radiance sets the faces' light)."""
    panels = []
    for s in (side, -side):
        for _ in range(int(rng.integers(0, 4))):
            x, z0, length, height = s * _u(rng, 12.0, 45.0), _u(rng, 10.0, 180.0), _u(rng, 15.0, 80.0), _u(rng, 6.0, 35.0)
            face = sky * _u(rng, 0.2, 0.7)
            ratio = _u(rng, 0.2, 0.6) if rng.uniform() < 0.7 else _u(rng, 1.3, 2.0)  # windows darker, or lit
            panels.append(Panel("x", x, (z0, z0 + length), (0.0, height), face * ratio, (0.85, 0.9, 0.95),
                                cells=(max(int(length / 3.2), 1), max(int(height / 3.3), 1)), fill=_u(rng, 0.45, 0.7),
                                frame=1.0 / ratio, kind="facade"))
    for _ in range(int(rng.integers(0, 4))):  # far buildings facing the camera
        x0, z, width, height = _u(rng, -80.0, 60.0), _u(rng, 150.0, 400.0), _u(rng, 20.0, 80.0), _u(rng, 10.0, 60.0)
        face = sky * _u(rng, 0.2, 0.7)
        ratio = _u(rng, 0.3, 0.7)
        panels.append(Panel("z", z, (x0, x0 + width), (0.0, height), face * ratio, (0.85, 0.9, 0.95),
                            cells=(max(int(width / 3.2), 1), max(int(height / 3.3), 1)), fill=_u(rng, 0.45, 0.7),
                            frame=1.0 / ratio, kind="facade"))
    panels += _signals(rng, int(rng.integers(0, 4)))
    poles = ()
    if rng.uniform() < 0.5:  # catenary poles between the tracks
        x, period = side * _u(rng, 1.8, 2.3), _u(rng, 45.0, 65.0)
        z0 = _u(rng, 5.0, period)
        poles = tuple(Occluder(x - 0.15, z, x + 0.15, z, height_m=7.0, radiance=sky * _u(rng, 0.1, 0.3))
                      for z in np.arange(z0, Z_FAR_M, period))
    return tuple(panels), poles


def weather(rng: np.random.Generator, outdoors: bool) -> Weather | None:
    """Rain or snow (outdoors) and lens flare, each with some probability; None when there is none."""
    rain = _u(rng, 0.1, 0.8) if outdoors and rng.uniform() < 0.25 else 0.0
    snow = _u(rng, 0.1, 0.6) if outdoors and not rain and rng.uniform() < 0.12 else 0.0
    flare = _u(rng, 0.2, 1.0) if rng.uniform() < 0.3 else 0.0
    return Weather(rain, snow, flare) if rain or snow or flare else None
