"""Clutter in the renderer (sim.clutter, Panel, Weather, daylight) and what the estimator makes of it."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from calib.camera import CameraModel
from calib.level import project_level_points
from calib.linefit import LineFit
from estimator.bandgeometry import BandRanges, Calibration
from estimator.pipeline import Estimator, EstimatorSettings, whole_band_width_px
from estimator.segment import SECOND_LOOK_MAX_WIDTH_PX, dark_band, instance_from_mask
from estimator.stock import StockCandidate
from sim import clutter
from sim.presets import _front_for_band_range, daylight, preset_sequence
from sim.rig import default_rig
from sim.scene import Lighting, Panel, Scene, Track, TrainGeometry, Weather
from sim.turnout import render_scene

RIG = default_rig(8.0)
GEOM = TrainGeometry(window_height_m=0.793)
STOCK = (StockCandidate.exact("s", GEOM),)  # the renderer builds its cars exactly
CAL = Calibration(RIG.camera, RIG.pitch_rad, RIG.roll_rad)
DARK = Lighting(ambient=0.0005, wall_lamps=False, own_headlights=False)


def _px(x, h, z):
    """Pixel of the level-frame point at lateral x, height h above the rail, depth z."""
    q = project_level_points(RIG.camera, np.array([[x, RIG.height_above_rail_m - h, z]]), RIG.pitch_rad, RIG.roll_rad)[0]
    return int(round(q[1])), int(round(q[0]))


def _render(scene, seed=0):
    return render_scene(RIG, scene, np.random.default_rng(seed), ss=1)


def test_a_panel_is_drawn_where_its_rectangle_projects_and_its_cells_are_lit_between_dark_frames():
    # a sign facing the camera at 20 m: 2 m wide, 1 m tall, 4 x 1 cells lit over half their size
    sign = Panel("z", 20.0, (-1.0, 1.0), (1.5, 2.5), 0.8, (1.0, 1.0, 1.0), cells=(4, 1), fill=0.5, frame=0.0)
    img = _render(Scene(None, lighting=DARK, panels=(sign,))).image.max(axis=2)
    cell_centre = _px(-0.75, 2.0, 20.0)  # the first cell's centre: lit
    between = _px(-0.5, 2.0, 20.0)  # between the first and second cells: the dark frame
    outside = _px(-1.3, 2.0, 20.0)  # beside the panel
    assert img[cell_centre] > 200 and img[between] < 40 and img[outside] < 40
    # a ceiling strip (plane "h") lies above the camera: not in this pitched telephoto's view at 8 deg
    strip = Panel("h", 5.0, (-0.1, 0.1), (1.0, 160.0), 8.0)
    assert _render(Scene(None, lighting=DARK, panels=(strip,))).image.max() < 40
    # ... but at 20 m a wall panel at window height on the left wall is
    wall = Panel("x", -2.2 + clutter.ON_WALL_M, (19.0, 21.0), (1.6, 2.2), 0.8)
    assert _render(Scene(None, lighting=DARK, panels=(wall,))).image.max(axis=2)[_px(-2.2, 1.9, 20.0)] > 200


def _station_scene(seed=3):
    rng = np.random.default_rng(seed)
    track = Track(4.0, 0.0, 0.0)
    return Scene(GEOM, track, front_m=_front_for_band_range(GEOM, track, 30.0), n_cars=2, seed=5,
                 lighting=Lighting(passengers=0.4, blinds=0.3), panels=clutter.station(rng, 1.0, 5.0),
                 weather=Weather(flare=1.0))


def test_a_cluttered_frame_and_its_twin_have_the_same_trains_and_truth():
    scene = _station_scene()
    twin = scene.uncluttered()
    assert scene.cluttered and not twin.cluttered and twin.panels == () and twin.weather is None
    a, b = _render(scene), _render(twin)
    assert [i["columns"] for i in a.instances] == [i["columns"] for i in b.instances]
    assert np.array_equal(a.mask, b.mask)
    assert np.abs(a.image.astype(int) - b.image.astype(int)).sum() > 0


def test_weather_is_fixed_by_the_scenes_seed_and_adds_light():
    wet = Scene(None, lighting=replace(DARK, tunnel=False, sky=0.5, ambient=0.1), weather=Weather(rain=0.5))
    dry = replace(wet, weather=None)
    a, b, c = _render(wet, 1), _render(wet, 1), _render(dry, 1)
    assert np.array_equal(a.image, b.image)
    assert a.image.astype(float).mean() > c.image.astype(float).mean()
    assert not np.array_equal(_render(replace(wet, seed=9), 1).image, a.image)


def test_by_day_the_windows_are_darker_than_the_body_and_people_and_blinds_darken_some():
    rng = np.random.default_rng(2)
    light = replace(daylight(rng), passengers=0.0, blinds=0.0, glass_dirt=0.0, window_reflection=0.0)
    track = Track(4.0, 0.0, 0.0)
    scene = Scene(GEOM, track, front_m=_front_for_band_range(GEOM, track, 25.0), n_cars=1, lighting=light, seed=4)
    fr = _render(scene)
    gray = fr.image.mean(axis=2)
    band = fr.mask == 1
    around = np.zeros_like(band)
    rows = np.flatnonzero(band.any(axis=1))
    cols = np.flatnonzero(band.any(axis=0))
    around[rows[0] - 12:rows[0] - 3, cols[0]:cols[-1]] = True  # the body just above the windows
    assert dark_band(gray, band) and np.median(gray[band]) < 0.6 * np.median(gray[around])
    assert not dark_band(_render(replace(scene, lighting=Lighting())).image.mean(axis=2), band)  # by night: lit
    # passengers in every window: part of each window's light is gone (by night, where glass is bright)
    lit = replace(scene, lighting=Lighting())
    plain, people = _render(lit), _render(replace(lit, lighting=Lighting(passengers=1.0)))
    assert people.image[band].astype(float).mean() < 0.9 * plain.image[band].astype(float).mean()


def test_dark_bands_are_ranged_on_their_edges_as_lit_ones_are():
    rng = np.random.default_rng(7)
    est = Estimator(EstimatorSettings(CAL, STOCK, camera_height_above_rail_m=RIG.height_above_rail_m), None)
    errs = []
    for scene, sensor in preset_sequence("open-air-day", RIG, GEOM, 4, rng):
        fr = render_scene(RIG, scene, rng, ss=2, sensor=sensor)
        for true in fr.instances:
            inst = instance_from_mask(fr.mask == true["mask_id"], (0, 0), 1.0)
            if true["pixels"] < 200 or inst is None:
                continue
            res = est.range(fr.image, [inst])  # one car at a time: each detection is that car's
            assert res.rejected == []
            at = {c["u"]: c["range_m"] for c in true["columns"]}
            errs += [abs(x["range_m"] / at[x["u"]] - 1) for d in res.detections for x in d["samples"] if x["u"] in at]
    assert len(errs) >= 200 and np.median(errs) < 0.005


def test_a_door_header_strip_at_window_height_is_not_reported_as_a_train():
    # the lit header over a platform's screen doors, on our left: door-wide lit rectangles 2.45-2.7 m above the rail
    header = Panel("x", -1.75, (8.0, 60.0), (2.45, 2.7), 1.0, cells=(22, 1), fill=0.83, frame=0.05)
    fr = _render(Scene(None, lighting=DARK, panels=(header,)))
    lit = fr.image.max(axis=2) > 60
    inst = instance_from_mask(lit, (0, 0), 0.9)
    est = Estimator(EstimatorSettings(CAL, STOCK, camera_height_above_rail_m=RIG.height_above_rail_m), None)
    res = est.range(fr.image, [inst])
    assert res.detections == []
    # ranged as a band its edges lie far below the windows' heights (it is thin, so it ranges far): rejected, saying so
    assert [b["check"] for b in res.rejected] == ["height"] and "below the stock's 1.85 m" in res.rejected[0]["reason"]


@pytest.mark.parametrize("name", ["station", "open-air-day"])
def test_the_new_presets_render_their_target_and_their_clutter(name):
    rng = np.random.default_rng(1)
    seq = preset_sequence(name, RIG, GEOM, 2, rng)
    assert all(s.cluttered and s.has_train for s, _ in seq)
    assert seq[0][0].panels == seq[1][0].panels  # the place does not change between frames
    fr = render_scene(RIG, seq[0][0], rng, ss=1, sensor=seq[0][1])
    assert fr.instances and fr.mask.max() >= 1


def _band_at(x_m, z_m, heading_rad, height_m, n=5):
    """BandRanges of a band whose samples lie on a side line through (x_m, z_m) at heading_rad (ranges at 1 m)."""
    d = np.array([np.sin(heading_rad), np.cos(heading_rad)])
    p = (np.array([x_m, z_m]) + np.linspace(-1, 1, n)[:, None] * d) / height_m
    side = LineFit(p.mean(axis=0), -d, 0.0, np.ones(n, bool))  # a fit's direction may point either way
    zeros = np.zeros(n)
    return BandRanges(u=zeros, v_top=zeros, v_bottom=zeros, range_m=np.hypot(p[:, 0], p[:, 1]), range_sigma_m=zeros,
                      p_xz_m=p, side=side)


def test_a_whole_cars_width_in_the_image_is_its_band_ends_projected_along_its_side():
    cam = CameraModel((1280, 720), 2950.0, 2950.0, 639.5, 359.5)  # a pinhole, level: columns are fx X / Z
    cal = Calibration(cam, 0.0, 0.0)
    stock = STOCK[0]
    L = stock.band_length_m  # 9 windows at 2.1 m pitch, 1.2 m wide: 18 m
    assert L == pytest.approx(18.0)
    w = whole_band_width_px(cal, _band_at(4.0, 100.0, 0.0, 0.793), stock, 0.793, 3.5, np.radians(8))
    assert w == pytest.approx(2950 * 4.0 * (1 / (100 - L / 2) - 1 / (100 + L / 2)), rel=1e-9)
    # a heading beyond the limit is held at it: 30 deg measured on a narrow band counts as 8
    h = np.radians(8)
    ends = [(4.0 + s * L / 2 * np.sin(h), 100.0 + s * L / 2 * np.cos(h)) for s in (-1, 1)]
    want = 2950 * abs(ends[0][0] / ends[0][1] - ends[1][0] / ends[1][1])
    assert whole_band_width_px(cal, _band_at(4.0, 100.0, np.radians(30), 0.793), stock, 0.793, 3.5, h) == \
        pytest.approx(want, rel=1e-9)
    # an end behind the camera: infinitely wide; no band length known: no answer
    assert whole_band_width_px(cal, _band_at(4.0, 5.0, 0.0, 0.793), stock, 0.793, 3.5, h) == np.inf
    assert whole_band_width_px(cal, _band_at(4.0, 100.0, 0.0, 0.793), replace(stock, window_pitch_m=None), 0.793,
                               3.5, h) is None


def test_the_second_look_keeps_far_cars_and_drops_a_narrow_lit_blob_where_a_car_would_span_far_more():
    est = Estimator(EstimatorSettings(CAL, STOCK, camera_height_above_rail_m=RIG.height_above_rail_m), None)

    def ranged(image, inst):
        """Detections of the band found by the network, and found by the second look."""
        return (len(est.range(image, [inst]).detections),
                len(est.range(image, [replace(inst, second_look=True)]).detections))

    # a lit panel one window wide at the windows' height, where the adjacent track's train has its side, 30 m ahead
    panel = Panel("x", 2.45, (29.4, 30.6), (1.85, 1.85 + 0.793), 1.0, frame=0.0)
    fr = _render(Scene(None, lighting=DARK, panels=(panel,)))
    blob = instance_from_mask(fr.image.max(axis=2) > 60, (0, 0), 0.5)
    assert blob is not None and blob.box[2] - blob.box[0] < SECOND_LOOK_MAX_WIDTH_PX
    # the network's find is ranged (it lies where a window can be); the second look's is not: a car of this
    # stock there spans hundreds of columns, and the network has seen such cars
    assert ranged(fr.image, blob) == (1, 0)
    # a car on the adjacent track 95 m ahead, seen by the camera pitched 5 deg down: narrow, and kept either way
    rig = default_rig(5.0)
    est = Estimator(EstimatorSettings(Calibration(rig.camera, rig.pitch_rad, rig.roll_rad), STOCK,
                                      camera_height_above_rail_m=rig.height_above_rail_m), None)
    track = Track(4.0, 0.0, 0.0)
    scene = Scene(GEOM, track, front_m=_front_for_band_range(GEOM, track, 95.0, 0), n_cars=1, lighting=DARK)
    fr = render_scene(rig, scene, np.random.default_rng(0), ss=1)
    car = instance_from_mask(fr.mask == fr.instances[0]["mask_id"], (0, 0), 0.5)
    assert car.box[2] - car.box[0] < SECOND_LOOK_MAX_WIDTH_PX
    assert ranged(fr.image, car) == (1, 1)
