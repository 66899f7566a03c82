"""Scene sequences: the seed paper's four turnout scenes, and a random sampler for training data.

Presets (named after the seed's scenes; ranges follow the rig: about 15-45 m
with the default 8 deg pitch, 45-100 m below 6.5 deg):
- ``parallel``: the target on the adjacent parallel track, moving away, a
  pillar between the tracks hiding part of it;
- ``glare``: the target on the crossover (1:9), coming towards the camera
  with its headlights on (the exposure drops);
- ``windows-only``: body dark, only the lit windows and a red tail light;
- ``single-car``: one carriage on the parallel track.
- ``station``: the target alongside in an underground station: ceiling light
  strips, a platform with a lit edge and screen doors, lit advertising panels,
  signs, signals (``sim.clutter.station``); passengers and blinds in its
  windows, lens flare now and then;
- ``open-air-day``: the target on the adjacent track by day: its body bright,
  its windows darker (reflections, dirt, blinds, passengers), the sky, buildings
  with rows of windows, catenary poles, rain now and then
  (``sim.clutter.open_air``);
- ``random``: ranges about 10-150 m, either side, headings, 1-4 cars, all
  lighting cases, occluders, noise levels, and frames with no train at all
  (tunnel lamps only, or a head-on train's lights far ahead); half the frames
  cluttered (a station, a tunnel's lit panels, or open air by day, with its
  daylight train), the frames with no train too: the hard negatives.

Every cluttered frame's scene has an uncluttered twin (``Scene.uncluttered``):
the same trains and lights without the panels and the weather.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from sim import clutter
from sim.rig import Rig
from sim.scene import Lighting, Occluder, Scene, Track, TrainGeometry
from sim.sensor import Sensor

__all__ = ["PRESETS", "SETTINGS", "preset_sequence", "random_frame", "range_interval_m", "daylight"]

PRESETS = ("parallel", "glare", "windows-only", "single-car", "station", "open-air-day", "random")
SETTINGS = ("plain", "station", "tunnel", "open-air-day")  # the random sampler's places, drawn 50 / 20 / 15 / 15 %
TURNOUT_1_IN_9_DEG = float(np.degrees(np.arctan(1 / 9)))
TRACK_SPACING_M = 4.0
FRAME_RATE_HZ = 25.0


def range_interval_m(rig: Rig) -> tuple[float, float]:
    """Where the rig sees an adjacent train's band (the issue's figures for its two pitches)."""
    return (15.0, 45.0) if rig.pitch_deg >= 6.5 else (45.0, 100.0)


def _front_for_band_range(geometry: TrainGeometry, track: Track, range_m: float, car: int = 0) -> float:
    """Along-track position of the front end that puts car ``car``'s band centre at ``range_m``."""
    u = track.direction
    c = np.array([track.x_m, track.z_m])
    # along-track coordinate a of the point at horizontal range r: |c + a u| = r
    b = c @ u
    root = np.sqrt(max(b * b - (c @ c - range_m**2), 0.0))
    # of the two points at that range, the one ahead of the camera (larger Z)
    a = max((-b + root, -b - root), key=lambda t: (c + t * u)[1])
    return a + car * (geometry.car_length_m + geometry.car_gap_m) + geometry.car_length_m / 2


def _sequence(geometry, track, lighting, n_frames, r0, r1, n_cars, occluders=(), seed=0, car=0, panels=(), weather=None):
    fronts = [_front_for_band_range(geometry, track, r, car) for r in np.linspace(r0, r1, n_frames)]
    return [Scene(geometry, track, front_m=f, n_cars=n_cars, lighting=lighting, occluders=occluders, seed=seed,
                  panels=panels, weather=weather)
            for f in fronts]


def daylight(rng: np.random.Generator) -> Lighting:
    """Open air by day: a bright sky and ground, the target's body bright and its windows darker."""
    return Lighting(window=float(rng.uniform(0.02, 0.1)), window_variation=float(rng.uniform(0.1, 0.3)),
                    body=float(rng.uniform(0.2, 0.5)), ambient=float(rng.uniform(0.08, 0.25)), tunnel=False,
                    wall_lamps=False, own_headlights=False, sky=float(rng.uniform(0.5, 1.0)),
                    window_reflection=float(rng.uniform(0.0, 0.12)), glass_dirt=float(rng.uniform(0.0, 0.8)),
                    blinds=float(rng.uniform(0.0, 0.4)), passengers=float(rng.uniform(0.0, 0.5)))


def preset_sequence(name: str, rig: Rig, geometry: TrainGeometry, n_frames: int, rng: np.random.Generator,
                    setting: str | None = None):
    """``n_frames`` scenes of a preset, with the sensor setting of each frame.

    ``setting`` (one of ``SETTINGS``, the ``random`` preset only) fixes the random sampler's place.
    """
    if name not in PRESETS:
        raise ValueError(f"preset: must be one of {', '.join(PRESETS)}, got {name!r}")
    if setting is not None and name != "random":
        raise ValueError(f"setting: only the random preset draws a place, got preset {name!r}")
    if n_frames < 1:
        raise ValueError(f"frames: must be at least 1, got {n_frames}")
    lo, hi = range_interval_m(rig)
    seed = int(rng.integers(1 << 30))
    if name == "parallel":
        track = Track(TRACK_SPACING_M, 0.0, 0.0)
        pillar = (Occluder(TRACK_SPACING_M / 2, (lo + hi) / 2, TRACK_SPACING_M / 2, (lo + hi) / 2 + 2.5),)
        scenes = _sequence(geometry, track, Lighting(), n_frames, lo, hi, 3, pillar, seed)
    elif name == "glare":
        # on the crossover (1:9) towards our track, whose frog lies ahead at z_frog;
        # the train comes towards the camera with its front end (headlights) facing us
        z_frog = max(25.0, lo)
        track = Track(0.0, z_frog, 180.0 + TURNOUT_1_IN_9_DEG)
        light = Lighting(headlights=True, exposure=0.55, window=0.8)
        scenes = _sequence(geometry, track, light, n_frames, hi, max(lo, z_frog + 8.0), 2, (), seed)
    elif name == "windows-only":
        track = Track(TRACK_SPACING_M, 0.0, 0.0)
        light = Lighting(body=0.0005, tail_lights=True, own_headlights=False, wall_lamps=False, window=0.6)
        scenes = _sequence(geometry, track, light, n_frames, lo, hi, 2, (), seed, car=1)
    elif name == "single-car":
        track = Track(TRACK_SPACING_M, 0.0, 0.0)
        scenes = _sequence(geometry, track, Lighting(), n_frames, lo, hi, 1, (), seed)
    elif name == "station":
        track = Track(TRACK_SPACING_M, 0.0, 0.0)
        light = Lighting(passengers=0.3, blinds=0.15, glass_dirt=0.2)
        ceiling = float(rng.uniform(4.6, 5.6))
        scenes = [_in_station(sc, ceiling) for sc in
                  _sequence(geometry, track, light, n_frames, lo, hi, 3, (), seed, panels=clutter.station(rng, 1.0, ceiling),
                            weather=clutter.Weather(flare=0.6))]
    elif name == "open-air-day":
        track = Track(TRACK_SPACING_M, 0.0, 0.0)
        light = daylight(rng)
        panels, poles = clutter.open_air(rng, 1.0, light.sky)
        scenes = _sequence(geometry, track, light, n_frames, lo, hi, 3, poles, seed, panels=panels,
                           weather=clutter.weather(rng, outdoors=True))
    else:
        return [random_frame(rig, geometry, rng, setting) for _ in range(n_frames)]
    return [(s, Sensor()) for s in scenes]


def random_frame(rig: Rig, geometry: TrainGeometry, rng: np.random.Generator, setting: str | None = None):
    """One frame of the random sampler: ``(scene, sensor)``; ``setting`` (one of ``SETTINGS``) fixes the place."""
    sensor = Sensor(full_well_e=float(rng.uniform(2000, 12000)), read_noise_e=float(rng.uniform(2, 15)),
                    lens_psf_sigma_px=float(rng.uniform(0.5, 1.2)),
                    motion_blur_px=float(rng.choice([0.0, rng.uniform(1, 6)], p=[0.7, 0.3])),
                    motion_blur_deg=float(rng.uniform(-10, 10)))
    light = Lighting(window=float(rng.uniform(0.35, 1.0)), window_variation=float(rng.uniform(0.05, 0.35)),
                     body=float(10 ** rng.uniform(-3.5, -1.5)), ambient=float(10 ** rng.uniform(-3.5, -2)),
                     tunnel=bool(rng.uniform() < 0.85), wall_lamps=bool(rng.uniform() < 0.7),
                     lamp_spacing_m=float(rng.uniform(10, 30)), tail_lights=bool(rng.uniform() < 0.3),
                     third_train_light=float(rng.choice([0.0, rng.uniform(0.01, 0.1)], p=[0.8, 0.2])),
                     own_headlights=bool(rng.uniform() < 0.6))
    if setting is None:
        setting = str(rng.choice(SETTINGS, p=[0.5, 0.2, 0.15, 0.15]))
    elif setting not in SETTINGS:
        raise ValueError(f"setting: must be one of {', '.join(SETTINGS)}, got {setting!r}")
    side = float(rng.choice([-1.0, 1.0]))
    scene, sensor = _random_train(rig, geometry, rng, sensor, daylight(rng) if setting == "open-air-day" else light, side)
    if setting == "plain":
        return scene, sensor
    poles = ()
    if setting == "station":
        ceiling = float(rng.uniform(4.6, 5.6))
        scene = _in_station(replace(scene, lighting=replace(scene.lighting, tunnel=True)), ceiling)
        panels = clutter.station(rng, side, ceiling)
    elif setting == "tunnel":
        panels = clutter.tunnel(rng, scene.tunnel_left_x_m, scene.tunnel_right_x_m)
    else:
        panels, poles = clutter.open_air(rng, side, scene.lighting.sky)
    return replace(scene, panels=panels, occluders=scene.occluders + poles,
                   weather=clutter.weather(rng, outdoors=setting == "open-air-day")), sensor


def _in_station(scene: Scene, ceiling_m: float) -> Scene:
    """The scene in a station's hall: walls wide apart, its ceiling at ``ceiling_m`` (the light strips just below)."""
    return replace(scene, tunnel_left_x_m=-clutter.STATION_HALF_WIDTH_M, tunnel_right_x_m=clutter.STATION_HALF_WIDTH_M,
                   tunnel_height_m=ceiling_m + 0.05)


def _random_train(rig: Rig, geometry: TrainGeometry, rng: np.random.Generator, sensor: Sensor, light: Lighting,
                  side: float):
    """The random sampler's train (or none) under ``light``, on the ``side`` given."""
    if rng.uniform() < 0.15:  # no train: lamps, perhaps a head-on train's lights far ahead
        if rng.uniform() < 0.5:
            # on our own track, facing us: only its front face shows, no side, no band
            track = Track(float(rng.uniform(-0.3, 0.3)), float(rng.uniform(60, 150)), 180.0)
            head_on = Scene(geometry, track, front_m=0.0, n_cars=1,
                            lighting=replace(light, headlights=True, exposure=float(rng.uniform(0.4, 0.9))))
            return head_on, sensor
        return Scene(None, lighting=light), sensor
    heading = float(rng.uniform(-8, 8)) + (180.0 if rng.uniform() < 0.4 else 0.0)
    track = Track(side * float(rng.uniform(3.4, 5.0)), float(rng.uniform(0, 40)), heading)
    glare = heading > 90 and rng.uniform() < 0.5 and light.tunnel
    light = replace(light, headlights=glare, exposure=float(rng.uniform(0.5, 0.8)) if glare else float(rng.uniform(0.8, 1.3)))
    if light.tunnel and rng.uniform() < 0.4:  # lit windows with people and blinds in them
        light = replace(light, passengers=float(rng.uniform(0.1, 0.5)), blinds=float(rng.uniform(0.0, 0.3)),
                        glass_dirt=float(rng.uniform(0.0, 0.5)))
    n_cars = int(rng.integers(1, 5))
    r = float(rng.uniform(10, 150))
    occ = ()
    if rng.uniform() < 0.25:
        z = float(rng.uniform(0.3, 0.9)) * r
        occ = (Occluder(side * float(rng.uniform(1.6, 2.2)), z, side * float(rng.uniform(1.6, 2.2)), z + float(rng.uniform(0.5, 4))),)
    front = _front_for_band_range(geometry, track, r, int(rng.integers(0, n_cars)))
    return Scene(geometry, track, front_m=front, n_cars=n_cars, lighting=light, occluders=occ,
                 seed=int(rng.integers(1 << 30))), sensor
