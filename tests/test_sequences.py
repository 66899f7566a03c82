"""Moving sequences on a line (sim.sequences) and their zone truth, checked against the line's geometry."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from calib.config.files import load_line
from calib.track_geometry import CameraOnTrack
from sim.rig import default_rig
from sim.scene import Lighting, TrainGeometry
from sim.sequences import line_sequence

LINE = load_line(Path(__file__).parents[1] / "fleet_configs/lines/turnout-example.yaml").model
PATHS = {t.track_id: t.path() for t in LINE.tracks}
GEOM = TrainGeometry(window_height_m=0.793)
RIG5 = default_rig(5.0)


def seq(name="passing", frames=30, seed=0, rig=RIG5, **kw):
    return line_sequence(LINE, "T1", 0.0, rig, GEOM, name, frames, 25.0, np.random.default_rng(seed), **kw)


def test_the_rendered_train_stands_where_its_truth_says_on_the_line():
    s = seq()
    cam = CameraOnTrack.on(PATHS["T1"], 0.0)
    assert s.target_track == "T2" and s.at == "T1:0"
    for scene, _, _, truth in s.frames[::7]:
        tr = truth["trains"][0]
        # the scene's first car's front and its last car's rear, from its own track coordinates to the ground
        rear = scene.car_spans()[-1][0]
        for along, want in ((scene.front_m, tr["front_chainage_m"]), (rear, tr["rear_chainage_m"])):
            X = scene.track.x_m + along * scene.track.direction[0]
            Z = scene.track.z_m + along * scene.track.direction[1]
            gx, gy = cam.to_ground(X, Z)
            s_m, lat, _ = PATHS["T2"].nearest(gx, gy)
            assert s_m == pytest.approx(want, abs=6e-4) and lat == pytest.approx(0.0, abs=1e-6)  # truth to 1 mm
        assert abs(tr["front_chainage_m"] - tr["rear_chainage_m"]) == pytest.approx(3 * GEOM.car_length_m + 2 * GEOM.car_gap_m)


def test_a_passing_train_moves_at_a_steady_metro_speed_and_a_standing_one_stops_for_its_middle_third():
    s = seq(frames=60)
    t = np.array([f[2] for f in s.frames])
    front = np.array([f[3]["trains"][0]["front_chainage_m"] for f in s.frames])
    v = np.diff(front) / np.diff(t)  # the truth's chainages to 1 mm: speeds to 1 mm / 40 ms
    assert np.allclose(v, np.median(v), atol=0.03) and 8.0 <= abs(np.median(v)) <= 16.0
    assert all(f[3]["trains"][0]["speed_mps"] == pytest.approx(np.median(v), abs=0.03) for f in s.frames)
    st = seq("stand", frames=61)
    front = np.array([f[3]["trains"][0]["front_chainage_m"] for f in st.frames])
    speeds = [f[3]["trains"][0]["speed_mps"] for f in st.frames]
    assert np.ptp(front[21:40]) == 0.0 and speeds[25] == 0.0 and speeds[5] != 0.0 and speeds[55] != 0.0
    # it brakes and moves off at a metro's rate (1 m/s^2), its run the integral of its speed: no step
    t = np.array([f[2] for f in st.frames])
    assert np.max(np.abs(np.diff(speeds) / np.diff(t))) <= 1.0 + 1e-3
    mean_v = (np.array(speeds[1:]) + np.array(speeds[:-1])) / 2
    assert np.allclose(np.diff(front), mean_v * np.diff(t), atol=2e-3)


def test_dropped_frames_make_the_clock_jump_and_the_train_moves_with_the_clock():
    s = seq("dropped", frames=60, seed=3)
    t = np.array([f[2] for f in s.frames])
    gaps = np.round(np.diff(t) * 25).astype(int)
    assert set(gaps) > {1} and gaps.min() == 1 and gaps.max() <= 6
    front = np.array([f[3]["trains"][0]["front_chainage_m"] for f in s.frames])
    v = np.diff(front) / np.diff(t)
    assert np.allclose(v, np.median(v), atol=0.03)


def test_a_zone_is_occupied_exactly_when_the_trains_footprint_overlaps_it():
    s = seq(frames=200, seed=5)
    # the example line's T2-at-W2 is T2 between 92.05 and 122.05 m, wider (1.9 m each side) than a body (1.55 m):
    # a train on T2 is in it when its chainages overlap the interval (its footprint is sampled every 0.25 m, so an
    # overlap under that may go either way)
    a, b = 92.0464, 122.0464
    seen = set()
    for _, _, _, truth in s.frames:
        tr = truth["trains"][0]
        lo, hi = sorted((tr["front_chainage_m"], tr["rear_chainage_m"]))
        overlap = min(hi, b) - max(lo, a)
        z = {x["zone"]: x for x in truth["zones"]}["T2-at-W2"]
        if overlap > 0.25 or overlap < 0:
            assert z["occupied"] == (overlap > 0)
            seen.add(z["occupied"])
    assert seen == {True, False}


def test_what_the_truth_says_the_camera_sees_of_each_zone():
    # from T1:0 the crossover leaves the camera's own track (end on); pitched 8 deg down, T2 beyond 45 m is out of view
    truth = {z["zone"]: z for z in seq(frames=3).frames[0][3]["zones"]}
    assert truth["crossover"]["why"] == "end on" and truth["crossover"]["visible"] is False
    far = {z["zone"]: z for z in seq(frames=3, rig=default_rig(8.0)).frames[0][3]["zones"]}
    assert far["T2-at-W2"]["why"] == "out of view"
    # a pillar sequence adds its pillar to the world (and says so: a survey would add it to the line)
    p = seq("pillar", frames=3)
    assert len(p.added_occluders) == 1 and len(p.frames[0][0].occluders) == 4 * (len(LINE.occluders) + 1)


def test_glare_frames_are_overexposed_and_a_curving_target_track_is_refused():
    g = seq("glare", frames=24)
    over = [f[3]["overexposed"] for f in g.frames]
    assert sum(over) == 2 and all(f[1].exposure == (4.0 if o else 1.0) for f, o in zip(g.frames, over))
    with pytest.raises(ValueError, match="curves where the train would run"):
        seq(target="X1")
    with pytest.raises(ValueError, match="needs at least 329 frames at 25 frames/s, got 300"):
        seq("crossover", frames=300)  # too short a run for its first car to reach the crossover
    with pytest.raises(ValueError, match="from beyond the route's start"):
        seq("crossover", frames=2000)
    with pytest.raises(ValueError, match="sequence: must be one of"):
        seq("derailing")


def test_a_moving_camera_train_stands_a_quarter_of_the_run_then_moves_off_and_its_odometry_says_where():
    from sim.sequences import MOVE_OFF_MPS2, ODOMETRY_HZ

    s = seq("moving", frames=101)  # 4 s at 25 frames/s: standing to 1 s, then 0.8 m/s^2
    cams = np.array([f[3]["camera_chainage_m"] for f in s.frames])
    times = np.array([f[2] for f in s.frames])
    assert np.all(cams[times <= 1.0] == 0.0)
    assert cams[-1] == pytest.approx(0.5 * MOVE_OFF_MPS2 * 3.0**2, abs=1e-3)
    # the odometry: samples at 20 Hz from the start to past the last frame, the chainage to its noise
    t_odo, c_odo = np.array(s.odometry).T
    assert np.diff(t_odo) == pytest.approx(np.full(len(t_odo) - 1, 1 / ODOMETRY_HZ)) and t_odo[-1] >= times[-1]
    truth = np.interp(times, t_odo, c_odo)
    assert np.abs(truth - cams).max() < 0.1
    # the scene follows the camera: the target's (parallel) track drawn from where the camera is, its reference
    # point as much nearer as the camera moved on
    first, last = s.frames[0][0].track, s.frames[-1][0].track
    assert last.x_m == pytest.approx(first.x_m) and last.z_m == pytest.approx(first.z_m - cams[-1])
    assert seq("passing", frames=101).odometry == ()


def test_a_crossover_route_runs_on_the_lines_own_tracks_leg_by_leg():
    from sim.sequences import crossover_route

    r = crossover_route(LINE, PATHS, "T2", "T1")
    assert [leg[0] for leg in r.legs] == ["T2", "X1", "T1"]
    # a train on T2 towards the camera's track takes the crossover at W2 (T2:117.05, X1's end) to W1 (T1:60)
    assert r.legs[0][3] == pytest.approx(117.0464 + 150.0) and r.legs[0][4] == -1.0
    assert r.legs[1][3] == pytest.approx(57.2250, abs=1e-3) and r.legs[1][4] == -1.0 and r.legs[2][3] == 60.0
    for s_m in np.linspace(0.0, r.path.length_m, 97):
        track, c, d = r.on_line(float(s_m))
        x, y, h = r.path.pose(s_m)
        lx, ly, lh = PATHS[track].pose(c)  # the route's point and heading are the line track's, run either way
        # (to 0.1 mm: the line's X1 meets T2 to its survey's rounding, 0.02 mm)
        assert (float(x), float(y)) == pytest.approx((float(lx), float(ly)), abs=1e-4)
        assert np.cos(h - lh) == pytest.approx(d, abs=1e-9)


def test_a_train_on_the_crossover_is_drawn_car_by_car_on_chords_and_stands_then_backs_out():
    from sim.sequences import BOGIE_PITCH_SHARE, CROSSOVER_STAND

    n, fps = 401, 25.0  # 16 s: in, standing, out (shorter runs are slower: the train must stop in time)
    s = seq("crossover", frames=n)
    cam = CameraOnTrack.on(PATHS["T1"], 0.0)
    t = np.array([f[2] for f in s.frames])
    trains = [f[3]["trains"][0] for f in s.frames]
    v = np.array([tr["speed_mps"] for tr in trains])
    duration = (n - 1) / fps
    standing = (t > CROSSOVER_STAND[0] * duration + 1e-6) & (t < CROSSOVER_STAND[1] * duration - 1e-6)
    assert np.all(v[standing] == 0.0) and v[1] != 0.0 and v[-1] != 0.0
    front = np.array([tr["route_front_m"] for tr in trains])
    assert np.all(np.diff(front[t < duration * CROSSOVER_STAND[0]]) > 0) and np.all(np.diff(front[-10:]) < 0)
    on_x1 = [tr["cars"][0]["line_track"] for tr in trains]
    assert on_x1[0] == "T2" and "X1" in on_x1 and on_x1[-1] == "T2"  # it enters the crossover and backs out
    zones = [{z["zone"]: z["occupied"] for z in f[3]["zones"]} for f in s.frames]
    assert not zones[0]["crossover"] and all(z["crossover"] for z, st in zip(zones, standing) if st)
    for scene, _, _, truth in s.frames[::10]:
        assert len(scene.car_tracks) == 3 and scene.track == scene.car_tracks[0]
        for track, car in zip(scene.car_tracks, truth["trains"][0]["cars"]):
            # each car's bogie centres lie on its line track: the chord's points at +-pitch/2 of its middle
            mid = np.array([track.x_m, track.z_m]) - track.direction * GEOM.car_length_m / 2
            for o in (-1.0, 1.0):
                X, Z = mid + o * track.direction * BOGIE_PITCH_SHARE * GEOM.car_length_m / 2
                gx, gy = cam.to_ground(X, Z)
                best = min(abs(PATHS[k].nearest(gx, gy)[1]) for k in ("T2", "X1"))
                assert best == pytest.approx(0.0, abs=1e-4)  # (the route meets X1 to 0.02 mm)
            gx, gy = cam.to_ground(*mid)
            c, lat, _ = PATHS[car["line_track"]].nearest(gx, gy)
            assert c == pytest.approx(car["centre_chainage_m"], abs=0.05) and abs(lat) < 0.2  # the chord's sag
            assert car["distance_m"] == pytest.approx(np.hypot(*mid), abs=1e-3)


def test_cars_on_chords_render_where_the_truth_puts_them():
    from calib.level import rays_level
    from sim.turnout import render_scene

    s = seq("crossover", frames=401, lighting=Lighting(headlights=True, tail_lights=True))
    scene = s.frames[200][0]
    frame = render_scene(RIG5, scene, np.random.default_rng(0), ss=1)
    seen = {i["car"] for i in frame.instances}
    assert seen and seen <= {0, 1, 2}
    bodies = scene.bodies()
    # the train's lights on its ends only: headlights on car 0's front, tail lights on the last car's rear
    assert [(k, b.lighting.headlights, b.lighting.tail_lights) for k, b in bodies] == [(0, True, False), (1, False, False),
                                                                                         (2, False, True)]
    assert len({b.seed for _, b in bodies}) == 3  # each car's windows its own
    for k, body in bodies:
        if k not in seen or not body.side_visible:
            continue
        inst = next(i for i in frame.instances if i["car"] == k)
        P, nrm = body.side_plane()
        cols = [c for c in inst["columns"] if c["edges_visible"]]
        assert cols
        for c in cols[:: max(len(cols) // 5, 1)]:
            # the truth's range along its column is the distance to that car's own side plane
            v = (c["v_top"] + c["v_bottom"]) / 2
            d = rays_level(RIG5.camera, np.array([[c["u"], v]]), RIG5.pitch_rad, RIG5.roll_rad)[0]
            s_m = (P @ nrm) / (d[0] * nrm[0] + d[2] * nrm[1])
            assert c["range_m"] == pytest.approx(np.hypot(s_m * d[0], s_m * d[2]), rel=1e-6)
            assert frame.mask[int(round(v)), int(c["u"])] == k + 1


def test_a_following_train_runs_its_gap_behind_the_first_and_each_trains_footprint_fills_the_zones():
    s = seq("following", frames=100)
    pitch = GEOM.car_length_m + GEOM.car_gap_m
    length = 3 * pitch - GEOM.car_gap_m
    cam = CameraOnTrack.on(PATHS["T1"], 0.0)
    gaps = set()
    for scene, _, _, truth in s.frames[::9]:
        a, b = truth["trains"]
        gap = b["front_chainage_m"] - a["front_chainage_m"] - length
        assert 40.0 <= gap <= 60.0
        assert a["speed_mps"] == b["speed_mps"] < 0  # towards the camera, together
        # no faster than braking at 1 m/s^2 stops the second train in the gap: v^2 / (2 a) <= gap
        # (the truth keeps speeds to the mm/s and chainages to the mm: at the cap v^2 / 2 is the gap itself)
        assert a["speed_mps"] ** 2 / 2.0 <= gap + abs(a["speed_mps"]) * 5e-4 + 2e-3
        gaps.add(gap)
        # six bodies, car by car, each on T2 where its train's truth puts it (its centre half a car behind its front)
        assert scene.n_cars == 6 and len(scene.car_tracks) == 6
        want = a["car_centres_m"] + b["car_centres_m"]
        for track, centre in zip(scene.car_tracks, want):
            mid = np.array([track.x_m, track.z_m]) - track.direction * GEOM.car_length_m / 2
            c, lat, _ = PATHS["T2"].nearest(*cam.to_ground(*mid))
            assert c == pytest.approx(centre, abs=1e-3) and lat == pytest.approx(0.0, abs=1e-6)
        # a zone is occupied when either train's footprint lies in it: T2-at-W2 covers T2 92-122 m, against each train's ends
        (z,) = [x for x in truth["zones"] if x["zone"] == "T2-at-W2"]
        in_w2 = [min(t["front_chainage_m"], t["rear_chainage_m"]) < 122.0 + 0.25 and
                 max(t["front_chainage_m"], t["rear_chainage_m"]) > 92.0 - 0.25 for t in (a, b)]
        assert z["occupied"] == any(in_w2)
    assert max(gaps) - min(gaps) <= 2e-3  # one gap for the whole run (the truth keeps chainages to the mm)
    assert any(any(z["occupied"] for z in f[3]["zones"] if z["zone"] == "T2-at-W2") for f in s.frames)
