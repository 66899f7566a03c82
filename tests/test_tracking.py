"""Tracks across frames (estimator.tracking): a causal Kalman filter per carriage along the line's tracks.

The detections here are made from a known motion: a car's side on track T2 of the example line, its
samples placed on the side and then moved along their rays by one common relative range error a frame
(the samples of a band share their edge lines), as the estimator's ranges err.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from calib.config.schema import Mounting
from estimator.tracking import Observation, Tracker, TrackerSettings, observe
from estimator.train_setup import track_sides_of

LINE = Path(__file__).parents[1] / "fleet_configs/lines/turnout-example.yaml"
X1_END = 57.2250  # the example line's crossover X1: its chainage at W2 (its three pieces' lengths summed)
SIDES, _ = track_sides_of(LINE, "T1:0", Mounting())
BAND_M = 18.0
FPS = 25.0


def detection(s_centre, rel_error=0.0, n=30, lo=None, hi=None, stock=None, det_id=0):
    """A band of a car on T2 (ground y = -4) with its side 1.55 m towards T1, centred at chainage ``s_centre``
    (its visible part from ``lo`` to ``hi`` when given), every sample moved by ``rel_error`` along its ray."""
    a = s_centre - BAND_M / 2 if lo is None else lo
    b = s_centre + BAND_M / 2 if hi is None else hi
    gx = np.linspace(a, b, n)
    gy = np.full(n, -4.0 + 1.55)
    X, Z = SIDES.camera.to_level(gx, gy)
    X, Z = X * (1 + rel_error), Z * (1 + rel_error)
    r = np.hypot(X, Z)
    samples = [{"x_m": float(x), "z_m": float(z), "range_m": float(rr), "range_sigma_m": float(0.01 * rr)}
               for x, z, rr in zip(X, Z, r)]
    det = {"id": det_id, "samples": samples, "windows": {"length_m": BAND_M} if lo is None and hi is None else {}}
    if stock:
        det["candidates"] = [{"stock": k, "score": v} for k, v in stock.items()]
    return det


def test_an_observation_is_the_bands_centre_on_the_track_it_runs_beside():
    o = observe(detection(80.0), SIDES, BAND_M)
    assert o.track_id == "T2" and o.s_m == pytest.approx(80.0) and o.lateral_m == pytest.approx(1.55)
    # a range error of 1 % moves the centre along its ray: about 0.8 m at 80 m, within a sigma of what it says
    far = observe(detection(80.0, rel_error=0.01), SIDES, BAND_M)
    assert abs(far.s_m - 80.0) == pytest.approx(0.8, abs=0.1) and far.s_sigma_m == pytest.approx(0.8, abs=0.15)
    # a band cut by the frame's border: its visible part's centre, with half a band's doubt
    cut = observe(detection(80.0, lo=75.0), SIDES, BAND_M)
    assert cut.s_m == pytest.approx(82.0) and cut.s_sigma_m > BAND_M / 2
    assert observe(detection(600.0), SIDES, BAND_M) is None  # beyond the line's tracks


def in_columns(det, out_of_view):
    """The detection's samples in image column order (the car is right of the camera: its far end leftmost),
    and which of its ends run out of the image."""
    return {**det, "samples": det["samples"][::-1], "out_of_view": out_of_view}


def test_a_band_running_out_of_the_image_at_one_end_has_its_centre_half_a_band_from_the_end_in_view():
    # a car leaving the view at the right border (its near end, chainage 71-75, out of view): 80, not 82
    cut = observe(in_columns(detection(80.0, lo=75.0), ["right"]), SIDES, BAND_M)
    assert cut.s_m == pytest.approx(80.0, abs=0.05) and not cut.whole and 1.0 <= cut.s_sigma_m < 1.5
    # its far end out of view at the left (the image's top there): the centre from its near end
    far = observe(in_columns(detection(80.0, hi=84.0), ["left"]), SIDES, BAND_M)
    assert far.s_m == pytest.approx(80.0, abs=0.05)
    # both ends out of view, or neither (an occluder hid part of it): the visible part's midpoint, half a band's doubt
    for ends in (["left", "right"], []):
        mid = observe(in_columns(detection(80.0, lo=75.0), ends), SIDES, BAND_M)
        assert mid.s_m == pytest.approx(82.0) and mid.s_sigma_m > BAND_M / 2
    # a visible part longer than a car's band is not one car's end
    assert observe(in_columns(detection(80.0, lo=68.0, hi=95.0), ["right"]), SIDES, BAND_M).s_m == pytest.approx(81.5)


def _run(speed=-8.0, s0=120.0, frames=150, rel=0.01, seed=0, gap=()):
    rng = np.random.default_rng(seed)
    tr = Tracker()
    truth, raw, est, ids = [], [], [], []
    for k in range(frames):
        t = k / FPS
        s = s0 + speed * t
        if k in gap:
            tr.update(t, [])
            continue
        o = observe(detection(s, rel_error=float(rng.normal(0, rel))), SIDES, BAND_M)
        tracks = tr.update(t, [o])
        truth.append((s, speed))
        raw.append(o.s_m)
        (best,) = [x for x in tracks if x.last_seen_s == t]
        est.append((best.x[0], best.x[1], np.sqrt(best.P[0, 0]), np.sqrt(best.P[1, 1])))
        ids.append(best.track_id)
    return np.array(truth), np.array(raw), np.array(est), ids


def test_filtered_chainage_and_speed_beat_single_frames_and_their_sigmas_are_honest():
    settled = slice(50, None)  # after two seconds
    zs = []
    for seed in range(4):
        truth, raw, est, ids = _run(seed=seed)
        rmse_raw = np.sqrt(np.mean((raw[settled] - truth[settled, 0]) ** 2))
        rmse_f = np.sqrt(np.mean((est[settled, 0] - truth[settled, 0]) ** 2))
        assert rmse_f < 0.5 * rmse_raw
        assert np.sqrt(np.mean((est[settled, 1] - truth[settled, 1]) ** 2)) < 0.3
        zs.append((est[settled, 0] - truth[settled, 0]) / est[settled, 2])
        assert set(ids) == {0}
    # the sigmas: not optimistic, and not so wide as to say nothing (the car keeps its speed here, the
    # process noise allows it to brake: somewhat conservative)
    assert 0.4 < np.sqrt(np.mean(np.concatenate(zs) ** 2)) < 1.3


def test_a_car_hidden_for_a_few_frames_keeps_its_id():
    _, _, _, ids = _run(gap=range(40, 48))
    assert set(ids) == {0}


def test_a_track_is_confirmed_after_three_hits_and_ends_when_unseen_too_long():
    s = TrackerSettings()
    tr = Tracker(s)
    for k in range(3):
        (t,) = tr.update(k / FPS, [observe(detection(100.0 - 0.3 * k), SIDES, BAND_M)])
        assert t.confirmed == (k + 1 >= s.confirm_hits)
    tr.update(2 / FPS + s.max_unseen_s - 0.01, [])
    assert len(tr.tracks) == 1
    tr.update(2 / FPS + s.max_unseen_s + 0.05, [])
    assert tr.tracks == []
    with pytest.raises(ValueError, match="backwards"):
        tr.update(0.0, [])


def test_two_cars_of_one_train_are_two_tracks_that_keep_their_ids():
    tr = Tracker()
    for k in range(60):
        t = k / FPS
        front = 100.0 - 6.0 * t
        obs = [observe(detection(front + 11.4, det_id=0), SIDES, BAND_M),
               observe(detection(front + 11.4 + 22.8, det_id=1), SIDES, BAND_M)]
        if k % 2:
            obs.reverse()  # the frame lists them in any order
        tracks = tr.update(t, obs)
    by_s = sorted(tracks, key=lambda x: x.x[0])
    assert [x.track_id for x in by_s] == [0, 1]
    assert all(abs(x.x[1] + 6.0) < 0.3 for x in by_s)


def test_a_tracks_stock_is_decided_over_its_life_not_by_one_frame():
    tr = Tracker()
    for k in range(25):
        scores = {"a": 1.0, "b": 0.0} if k % 8 else {"a": 0.5, "b": 0.5}
        if k == 13:
            scores = {"a": 0.2, "b": 0.8}  # one frame ranged as the other stock
        (t,) = tr.update(k / FPS, [observe(detection(100.0 - 0.2 * k, stock=scores), SIDES, BAND_M)])
        if k:  # (the first frame: a tie)
            assert t.stock == "a"
    assert t.stock_scores()["a"] > 0.99


def test_observations_on_another_track_never_update_this_one():
    tr = Tracker()
    o = observe(detection(100.0), SIDES, BAND_M)
    tr.update(0.0, [o])
    other = Observation(5, "X1", 100.0, 0.5, 1.5, 0.1, True)
    tracks = tr.update(0.04, [other])
    assert sorted(t.line_track for t in tracks) == ["T2", "X1"]


def test_which_track_a_car_is_on_is_a_probability_from_its_side_and_the_track_spacing():
    # beside T2 well before the crossover: T2 (T1's side would lie 2.45 m from where it is)
    o = observe(detection(30.0), SIDES, BAND_M)
    p = dict(o.track_probabilities)
    assert set(p) == {"T1", "T2"} and p["T2"] > 0.999  # X1 starts at 60 m: the band's feet lie beyond its ends
    # a car on the crossover's straight (its side 1.55 m from X1's centre line, towards the camera)
    x1 = dict((k, v) for k, v in SIDES.tracks)["X1"]
    s = np.linspace(24.0, 33.0, 30)  # X1's straight: chainage 21.0 to 36.2
    x, y, h = x1.pose(s)
    # its right side: the crossover runs off to the right more steeply than the line of sight, so the camera
    # sees the side away from T1 (the left one faces away from it)
    side_x, side_y = x + 1.55 * np.sin(h), y - 1.55 * np.cos(h)
    X, Z = SIDES.camera.to_level(side_x, side_y)
    det = {"id": 0, "samples": [{"x_m": float(a), "z_m": float(b), "range_m": float(np.hypot(a, b)),
                                 "range_sigma_m": 0.01 * float(np.hypot(a, b))} for a, b in zip(X, Z)],
           "windows": {"length_m": BAND_M}}
    o = observe(det, SIDES, BAND_M)
    p = dict(o.track_probabilities)
    assert o.track_id == "X1" and p["X1"] > 0.95
    # over a track's life the probabilities multiply: a frame that could be either does not move it
    tr = Tracker()
    for k in range(10):
        tr.update(k / FPS, [observe(detection(30.0 - 0.1 * k), SIDES, BAND_M)])
    (t,) = tr.tracks
    assert t.line_track_probabilities()["T2"] > 0.999 and t.state()["line_track_probabilities"] == t.line_track_probabilities()


def test_a_band_straddling_a_tracks_end_is_on_it_when_half_its_feet_are():
    # T2 ends at chainage 400
    assert observe(detection(395.0), SIDES, BAND_M).track_id == "T2"  # 386-404: most feet on T2
    assert observe(detection(412.0), SIDES, BAND_M) is None  # 403-421: all beyond
    # 30 feet a metre apart, exactly half of them inside the ends (T1's and T2's at 400 m, less 0.01): on; one fewer: not
    end = 400.0 - 0.01
    half = observe(detection(0.0, lo=end - 14.5, hi=end + 14.5), SIDES, BAND_M)
    assert half is not None and half.track_id == "T2"
    assert observe(detection(0.0, lo=end - 13.5, hi=end + 15.5), SIDES, BAND_M) is None


def test_two_tracks_that_have_become_one_cars_go_on_as_the_older_one():
    from estimator.tracking import CarTrack

    def track(tid, s, v, seen, hits, confirmed=True, line="T2"):
        return CarTrack(tid, line, np.array([s, v]), np.diag([0.25, 1.0]), 1.55, 0.01, seen, hits, confirmed=confirmed)

    tr = Tracker()
    tr._time, tr._frame = 1.0, 25
    # the older (id 3, last seen at 0.9 s) and a younger twin (id 7, seen at 1.0 s, 1 m on, nearly the same speed);
    # a car of the same train 24 m on, and a car on T1 at the same chainage: neither is a twin
    tr.tracks = [track(7, 81.0, -10.5, 1.0, [24, 25], confirmed=False), track(3, 80.0, -10.0, 0.9, [20, 21, 22]),
                 track(9, 104.0, -10.0, 1.0, [23, 24, 25]), track(4, 80.5, -10.0, 1.0, [24, 25], line="T1")]
    live = tr.update(1.0, [])
    assert sorted(t.track_id for t in live) == [3, 4, 9]
    merged = next(t for t in live if t.track_id == 3)
    # it goes on with the state of the one seen last, its hits joined, confirmed
    assert merged.x[0] == 81.0 and merged.x[1] == -10.5 and merged.last_seen_s == 1.0
    assert merged.hits == [20, 21, 22, 24, 25] and merged.confirmed
    # moving apart in speed (more than 3 m/s): two cars, not one
    tr.tracks = [track(3, 80.0, -10.0, 1.0, [25]), track(7, 81.0, -14.0, 1.0, [25])]
    assert len(tr.update(1.0, [])) == 2


def test_a_tracks_range_is_the_distance_to_its_side_and_its_sigma_the_ranges_gradient_on_its_variances():
    from estimator.tracking import CarTrack, track_range

    # T2 runs along ground x at y = -4 from the camera's foot (0, 0); the side 1.55 m to T2's left, at y = -2.45
    assert (SIDES.camera.x_m, SIDES.camera.y_m) == pytest.approx((0.0, 0.0))
    t = CarTrack(0, "T2", np.array([80.0, -8.0]), np.diag([0.25, 1.0]), 1.55, 0.04, 0.0)
    r, sigma = track_range(t, SIDES)
    assert r == pytest.approx(np.hypot(80.0, 2.45))
    assert sigma == pytest.approx(np.sqrt((80.0 / r) ** 2 * 0.25 + (2.45 / r) ** 2 * 0.04))
    # near, the lateral variance weighs more: at 3 m along, its share is about 2.45 / 3.9 of it
    near = CarTrack(0, "T2", np.array([3.0, 0.0]), np.diag([0.0, 1.0]), 1.55, 0.04, 0.0)
    assert track_range(near, SIDES) == pytest.approx((np.hypot(3.0, 2.45), 0.2 * 2.45 / np.hypot(3.0, 2.45)))


def test_a_car_not_seen_moves_with_its_train_and_a_car_entering_the_view_starts_at_its_pace():
    # a train of two cars at -8 m/s; after 2 s its rear car is hidden (a pillar) for 1 s while its front car is seen
    def run(with_mate):
        tr = Tracker()
        for k in range(75):
            t = k / FPS
            front = 100.0 - 8.0 * t
            obs = [observe(detection(front + 11.4 + 22.8, det_id=1), SIDES, BAND_M)] if k < 50 else []
            if with_mate:
                obs.append(observe(detection(front + 11.4, det_id=0), SIDES, BAND_M))
            tr.update(t, obs)
        return {t.track_id: t for t in tr.tracks}
    alone = run(False)[0]
    both = run(True).values()
    rear = [t for t in both if t.x[0] > 60.0 and t.detection is None][0]
    front = [t for t in both if t.detection is not None][0]
    true_rear = 100.0 - 8.0 * 74 / FPS + 11.4 + 22.8
    # with its train beside it the hidden car's speed is the train's, to a small sigma; its place follows
    assert rear.x[1] == pytest.approx(front.x[1], abs=0.05) and front.x[1] == pytest.approx(-8.0, abs=0.2)
    assert np.sqrt(rear.P[1, 1]) < 0.3 and abs(rear.x[0] - true_rear) < 0.3
    # alone, it goes on at its own filtered speed, its sigma growing (no train to lean on)
    assert np.sqrt(alone.P[1, 1]) > np.sqrt(rear.P[1, 1])
    # a car entering the view beside a tracked train starts at the train's speed, not at rest
    tr = Tracker()
    for k in range(30):
        tr.update(k / FPS, [observe(detection(100.0 - 8.0 * k / FPS, det_id=0), SIDES, BAND_M)])
    t = 30 / FPS
    tracks = tr.update(t, [observe(detection(100.0 - 8.0 * t, det_id=0), SIDES, BAND_M),
                           observe(detection(100.0 - 8.0 * t - 22.8, det_id=1), SIDES, BAND_M)])
    new = [k for k in tracks if not k.confirmed][0]
    assert new.x[1] == pytest.approx(-8.0, abs=0.5)
    # a car on another track, or on another side line, is not of this train
    other = Tracker()
    for k in range(30):
        other.update(k / FPS, [observe(detection(100.0 - 8.0 * k / FPS, det_id=0), SIDES, BAND_M)])
    far = observe(detection(100.0 - 8.0 * t - 22.8, det_id=1), SIDES, BAND_M)
    moved = Observation(far.det_id, far.track_id, far.s_m, far.s_sigma_m, far.lateral_m + 1.0, far.lateral_sigma_m,
                        far.whole, far.stock_scores, far.track_probabilities, far.chainages)
    tracks = other.update(t, [observe(detection(100.0 - 8.0 * t, det_id=0), SIDES, BAND_M), moved])
    assert [k for k in tracks if not k.confirmed][0].x[1] == 0.0


def test_a_bands_end_at_a_fixed_occluders_edge_is_not_its_cars_end():
    import dataclasses

    from estimator.plausibility import ground_rays
    from estimator.tracking import occluded_ends

    # the visible part 75-89 of a car centred at 80, its near end (the right one in the image) at a pillar's edge:
    # the pillar 40 m ahead between the tracks, from the ray to that end outwards (further right)
    cam = SIDES.camera
    det = in_columns(detection(80.0, lo=75.0), [])
    side_y = -4.0 + 1.55

    def pillar(from_ray_m):
        y_edge = side_y * 40.0 / (75.0 + from_ray_m)  # where the ray to 75 (+ an offset along the side) crosses x = 40
        return ((40.0, y_edge), (40.5, y_edge), (40.5, -3.5), (40.0, -3.5))
    assert cam.x_m == pytest.approx(0.0) and cam.y_m == pytest.approx(0.0)
    for offset_m, hidden in ((0.0, ["right"]), (-0.2, ["right"]), (-12.0, [])):  # 12 m on: 6 mrad off
        sides = dataclasses.replace(SIDES, occluders=(pillar(offset_m),))
        _, _, ray, r, _ = ground_rays(det, sides)
        assert occluded_ends(ray, r, sides) == hidden
    sides = dataclasses.replace(SIDES, occluders=(pillar(0.0),))
    o = observe(det, sides, BAND_M)
    assert not o.whole and o.s_m == pytest.approx(80.0, abs=0.05)  # from its far end, not the visible part's 82
    # the same pillar beyond the band (farther than its end) hides nothing of it
    far = ((140.0, side_y * 140.0 / 75.0), (140.5, side_y * 140.0 / 75.0), (140.5, -9.0), (140.0, -9.0))
    sides = dataclasses.replace(SIDES, occluders=(far,))
    _, _, ray, r, _ = ground_rays(det, sides)
    assert occluded_ends(ray, r, sides) == []


def test_track_scores_match_confirmed_tracks_to_true_cars_and_count_id_switches_and_errors():
    from estimator.evaluate import track_scores

    # two cars (centres 100 and 77.2 at t = 0) running at -10 m/s on T2; 3 s at 10 frames/s
    truth, results = [], []
    for k in range(30):
        t = k / 10
        centres = [100.0 - 10 * t, 77.2 - 10 * t]
        truth.append({"file": f"f{k}.jpg", "time_s": t, "camera_chainage_m": 0.0, "scene": {"n_cars": 2},
                      "trains": [{"line_track": "T2", "front_chainage_m": centres[0] + 11.0,
                                  "rear_chainage_m": centres[1] - 11.0, "speed_mps": -10.0}]})
        # car 0: track 1, 0.5 m ahead, speed 0.2 m/s fast; car 1: track 2, then from frame 20 track 3 (a switch);
        # a tentative track, one on T1 and one 20 m off any car are not scored
        tracks = [{"id": 1, "confirmed": True, "line_track": "T2", "chainage_m": centres[0] + 0.5, "speed_mps": -10.2},
                  {"id": 2 if k < 20 else 3, "confirmed": True, "line_track": "T2", "chainage_m": centres[1],
                   "speed_mps": -10.0},
                  {"id": 4, "confirmed": False, "line_track": "T2", "chainage_m": centres[1], "speed_mps": 0.0},
                  {"id": 5, "confirmed": True, "line_track": "T1", "chainage_m": centres[1], "speed_mps": 0.0},
                  {"id": 6, "confirmed": True, "line_track": "T2", "chainage_m": centres[0] + 20.0, "speed_mps": 0.0}]
        # track 1 seen as detection 7 in even frames, which placed the car 2 m ahead (T1's observation is not its)
        dets = [{"id": 7, "observation": {"line_track": "T2", "chainage_m": centres[0] + 2.0}}] if k % 2 == 0 else []
        tracks = [{**x, "chainage_sigma_m": 0.5, "detection": 7 if x["id"] == 1 and k % 2 == 0 else None} for x in tracks]
        results.append({"source": f"/r/f{k}.jpg", "tracks": tracks, "detections": dets})
    sc = track_scores(truth, results)
    # filtered against the single frames that placed the car, paired on the 15 frames track 1 was seen
    assert sc["paired_samples"] == 15 and sc["filtered_rmse_beyond_45_m"] == pytest.approx(0.5)
    assert sc["single_frame_rmse_beyond_45_m"] == pytest.approx(2.0)
    # the sigmas, a track the unit: track 1 z = 0.5 / 0.5, tracks 2 and 3 z = 0 (after the first second)
    assert sc["sigmas"]["bands"] == 3 and sc["sigmas"]["band_z_rms"] == pytest.approx(np.sqrt(1 / 3))
    assert sc["id_switches"] == 1 and sc["cars"] == 2 and sc["matched"] == 60
    # beyond 45 m along the track: car 0 until its centre passes 45 m (t < 5.5 s: all 30 frames), car 1 while
    # 77.2 - 10 t > 45 (t < 3.22 s: all 30); errors 0.5 and 0
    assert sc["chainage_samples"] == 60 and sc["chainage_rmse_beyond_45_m"] == pytest.approx(np.sqrt(0.125), abs=1e-3)
    # speeds after the first second (frames 11-29: 19 frames a car): errors 0.2 and 0
    assert sc["speed_samples"] == 38 and sc["speed_rmse_mps"] == pytest.approx(np.sqrt(0.02), abs=1e-3)
    # truths written before car_centres_m: the centres from the train's ends with the renderer's 0.8 m gap
    with_centres = [{**t, "trains": [{**t["trains"][0], "car_centres_m": [100.0 - 10 * t["time_s"] + 5.0,
                                                                          77.2 - 10 * t["time_s"]]}]} for t in truth]
    assert track_scores(with_centres, results)["chainage_rmse_beyond_45_m"] == pytest.approx(np.sqrt(4.5 ** 2 / 2), abs=1e-3)


def test_a_tracks_state_is_its_filter_rounded_to_a_millimetre_with_its_sigmas_and_evidence():
    from estimator.tracking import CarTrack

    t = CarTrack(7, "T2", np.array([80.123456, -9.87654]), np.array([[0.05, 0.09], [0.09, 0.3]]), 1.5432109, 0.001,
                 3.1415926, [1, 2, 3], confirmed=True, stock_loglik={"a": np.log(0.3), "b": np.log(0.1)},
                 detection=4, line_track_loglik={"T2": np.log(0.6), "X1": np.log(0.2)}, train_id=2)
    assert t.state() == {"id": 7, "line_track": "T2", "confirmed": True, "detection": 4, "chainage_m": 80.123,
                         "chainage_sigma_m": 0.224, "speed_mps": -9.877, "speed_sigma_mps": 0.548, "lateral_m": 1.543,
                         "lateral_sigma_m": 0.032, "last_seen_s": 3.142, "stock": "a",
                         "stock_scores": {"a": 0.75, "b": 0.25}, "line_track_probabilities": {"T2": 0.75, "X1": 0.25},
                         "train": 2}


def _car(tid, s, v, lateral=1.0, line_track="T2", confirmed=True, detection=0, hits=(1, 2, 3), p_v=0.25):
    from estimator.tracking import CarTrack
    return CarTrack(tid, line_track, np.array([s, v]), np.diag([0.04, p_v]), lateral, 0.01, 0.0, list(hits),
                    confirmed=confirmed, detection=detection)


def test_a_cars_train_mates_are_the_confirmed_cars_seen_beside_it_within_a_trains_span():
    tr = Tracker()
    me = _car(0, 10.0, -8.0, detection=None)
    ok = [_car(1, 130.0, -8.0, lateral=1.5), _car(2, -110.0, -8.0, lateral=0.5)]  # 120 m and 0.5 m: the limits
    not_mates = [_car(3, 200.0, -8.0), _car(4, 12.0, -8.0, line_track="T1"), _car(5, 30.0, -8.0, lateral=1.6),
                 _car(6, 30.0, -8.0, confirmed=False), _car(7, 30.0, -8.0, detection=None), _car(8, 10.5, 30.0)]
    not_mates[-1].x = np.array([131.0, 10.0])  # its speed (10) is near my chainage (10): speed is not a place
    tr.tracks = [me, *ok, *not_mates]
    assert {k.track_id for k in tr.mates(me)} == {1, 2}


def test_a_car_takes_its_trains_speed_to_its_sigma_and_a_seen_car_keeps_its_own():
    tr = Tracker()
    lone = _car(0, 10.0, 0.0, line_track="T1", detection=None)  # no mates: unchanged (and the others still done)
    hidden = _car(1, 40.0, 0.0, detection=None, p_v=1.0)
    seen = _car(2, 60.0, 3.0, detection=1, hits=(2, 3))  # seen this frame, not new: its own speed
    mates = [_car(3, 80.0, -8.0, p_v=0.09), _car(4, 100.0, -8.2, p_v=0.16), _car(5, 20.0, -7.9, p_v=0.01)]
    tr.tracks = [lone, hidden, seen, *mates]
    tr._move_with_trains()
    assert lone.x[1] == 0.0 and seen.x[1] == 3.0 and seen.P[1, 1] == 0.25
    # the mates' median speed -8.0 (seen's own 3.0 among them: the median of -8, -8.2, -7.9 and 3 is -7.95),
    # to their median variance and 0.2 m/s
    speeds, variances = [-8.0, -8.2, -7.9, 3.0], [0.09, 0.16, 0.01, 0.25]
    var = float(np.median(variances)) + 0.2**2
    k = 1.0 / (1.0 + var)
    assert hidden.x[1] == pytest.approx(k * float(np.median(speeds))) and hidden.P[1, 1] == pytest.approx(1.0 * var / (1.0 + var))


def test_occluded_ends_judge_both_ends_from_wherever_the_camera_stands():
    import dataclasses

    from calib.track_geometry import CameraOnTrack
    from estimator.tracking import occluded_ends

    cam = CameraOnTrack(5.0, 0.3, 0.02)
    side_y = -4.0 + 1.55

    def rays(lo, hi, n=20):
        gx = np.linspace(hi, lo, n)  # column order: the far end first (the car is right of the camera)
        w = np.stack([gx - cam.x_m, np.full(n, side_y) - cam.y_m], -1)
        r = np.linalg.norm(w, axis=1)
        return w / r[:, None], r

    def at_ray(s, x, beyond_m=3.0, towards=-1.0, depth_m=0.5):
        """A pillar at ground x whose edge lies on the ray from the camera to the side at chainage s, reaching
        ``beyond_m`` across (towards -y: right, beyond the near end; +y: left, beyond the far end)."""
        y = cam.y_m + (side_y - cam.y_m) * (x - cam.x_m) / (s - cam.x_m)
        return ((x, y), (x + depth_m, y), (x + depth_m, y + towards * beyond_m), (x, y + towards * beyond_m))
    ray, r = rays(75.0, 89.0)
    sides = lambda *occ: dataclasses.replace(SIDES, camera=cam, occluders=occ)  # noqa: E731
    assert occluded_ends(ray, r, sides(at_ray(75.0, 40.0))) == ["right"]
    # beyond the far end (left in the image, nearer the track's direction): its edge on the far end's ray
    far = at_ray(89.0, 40.0, towards=+1.0, beyond_m=0.5)
    assert occluded_ends(ray, r, sides(far)) == ["left"]
    assert occluded_ends(ray, r, sides(at_ray(75.0, 40.0), far)) == ["left", "right"]
    # a pillar a metre in front of the camera still borders the near end; one partly behind the camera does not
    assert occluded_ends(ray, r, sides(at_ray(75.0, cam.x_m + 0.6, beyond_m=0.005, depth_m=0.01))) == ["right"]
    behind = ((cam.x_m - 1.0, cam.y_m), (cam.x_m + 1.0, cam.y_m), (cam.x_m + 1.0, -3.0), (cam.x_m - 1.0, -3.0))
    assert occluded_ends(ray, r, sides(behind)) == []
    # a pillar that lies beyond the band's end (farther than it) hides nothing; the next one is still judged
    beyond = at_ray(75.0, 200.0)
    assert occluded_ends(ray, r, sides(beyond, at_ray(75.0, 40.0))) == ["right"]
    # a pillar that covers part of the band's inside at an end borders it; one wholly inside the band does not
    assert occluded_ends(ray, r, sides(at_ray(77.0, 40.0))) == ["right"]
    long_ray, long_r = rays(60.0, 100.0)
    assert occluded_ends(long_ray, long_r, sides(at_ray(80.0, 40.0, towards=+1.0, beyond_m=0.02))) == []
    # each occluder judged on its own: one behind the camera beside one that borders the end; occluders of
    # different corner counts together
    assert occluded_ends(ray, r, sides(behind, at_ray(75.0, 40.0))) == ["right"]
    assert occluded_ends(ray, r, sides(at_ray(75.0, 40.0), behind)) == ["right"]
    triangle = at_ray(75.0, 40.0)[:3]
    assert occluded_ends(ray, r, sides(triangle, far)) == ["left", "right"]
    # two samples are a band with two ends
    ray2, r2 = rays(75.0, 89.0, n=2)
    assert occluded_ends(ray2, r2, sides(at_ray(75.0, 40.0))) == ["right"]
    assert occluded_ends(ray2[:1], r2[:1], sides(at_ray(75.0, 40.0))) == []


def test_a_cut_bands_visible_part_may_be_up_to_its_stocks_tolerance_longer_than_a_cars_band():
    # 19 m seen of an 18 m band (within 15 %), cut at the near end: still one car's far end, the centre 9 m from it
    o = observe(in_columns(detection(80.0, lo=70.0, hi=89.0), ["right"]), SIDES, BAND_M)
    assert o.s_m == pytest.approx(80.0, abs=0.05)
    # 20.75 m seen (just over 18 m + 15 %, its samples 0.7 m apart): not one car's, whichever end is cut
    for cut in (["left"], ["right"]):
        o = observe(in_columns(detection(80.0, lo=69.25, hi=90.0), cut), SIDES, BAND_M)
        assert o.s_m == pytest.approx((69.25 + 90.0) / 2, abs=0.05)



def test_a_prediction_carries_the_state_on_at_constant_speed_and_adds_white_acceleration_noise():
    from estimator.tracking import CarTrack, predicted

    t = CarTrack(1, "T2", np.array([50.0, -8.0]), np.array([[0.3, 0.1], [0.1, 0.2]]), 1.5, 0.01, 0.0, [4, 5],
                 stock_loglik={"a": -1.0}, line_track_loglik={"T2": -0.5})
    dt, a = 0.4, 0.7
    p = predicted(t, dt, a)
    # x' = x + v dt; P' = F P F^T + a^2 [[dt^4/4, dt^3/2], [dt^3/2, dt^2]], written out
    assert p.x.tolist() == pytest.approx([50.0 - 8.0 * 0.4, -8.0])
    p00 = 0.3 + 2 * 0.4 * 0.1 + 0.4**2 * 0.2 + 0.49 * 0.4**4 / 4
    p01 = 0.1 + 0.4 * 0.2 + 0.49 * 0.4**3 / 2
    p11 = 0.2 + 0.49 * 0.4**2
    assert p.P.ravel().tolist() == pytest.approx([p00, p01, p01, p11])
    # the default noise is the tracker's (1.0 m/s^2: a metro's service braking)
    assert predicted(t, dt).P[1, 1] == pytest.approx(0.2 + 1.0 * 0.16)
    # a copy: the original and its evidence are untouched, and changing the copy's leaves them so
    assert t.x.tolist() == [50.0, -8.0] and t.P[0, 0] == 0.3
    p.hits.append(6)
    p.stock_loglik["a"] = 0.0
    p.line_track_loglik["T2"] = 0.0
    assert t.hits == [4, 5] and t.stock_loglik == {"a": -1.0} and t.line_track_loglik == {"T2": -0.5}
    assert p.track_id == 1 and p.line_track == "T2" and p.lateral_m == 1.5


def test_an_observations_sigmas_written_out_on_a_straight_track():
    import dataclasses

    # T2 runs along ground x (heading 0) 4 m right of the camera at the origin; the band's samples lie on its
    # side at y = -2.45 from x = 71 to 89, each range with a 1 % sigma: along the track a sample's range sigma
    # moves it by 0.01 x, across by 0.01 * 2.45; the yaw's sigma moves it across the ray by yaw * r, along the
    # track by yaw * 2.45 and across it by yaw * x (medians over x: 80)
    yaw, lat, along = 0.01, 0.05, 0.3
    sides = dataclasses.replace(SIDES, yaw_std_rad=yaw, lateral_std_m=lat, along_std_m=along)
    o = observe(detection(80.0), sides, BAND_M)
    assert o.whole and o.s_m == pytest.approx(80.0)
    assert o.s_sigma_m == pytest.approx(np.sqrt(0.8**2 + (yaw * 2.45) ** 2 + 0.15**2 + along**2), rel=1e-3)
    # shared from frame to frame: all of it but the ends' 0.15 m (the camera's own place is the same every frame)
    assert o.s_shared_sigma_m == pytest.approx(np.sqrt(0.8**2 + (yaw * 2.45) ** 2 + along**2), rel=1e-3)
    assert o.lateral_sigma_m == pytest.approx(np.sqrt((0.01 * 2.45) ** 2 + lat**2 + (yaw * 80.0) ** 2), rel=1e-3)
    assert all(round(p, 4) == p for _, p in o.track_probabilities)
    # cut at both ends: half the band's length more doubt, exactly
    cut = observe(in_columns(detection(80.0, lo=75.0), ["left", "right"]), sides, BAND_M)
    base = observe(in_columns({**detection(80.0, lo=75.0), "windows": {"length_m": BAND_M}}, []), sides, BAND_M)
    assert cut.s_sigma_m == pytest.approx(np.hypot(base.s_sigma_m, BAND_M / 2), rel=1e-6)
    # a band shorter than 0.9 of the stock's is not whole; without a stock's band length any length is
    short = {**detection(80.0), "windows": {"length_m": 15.0}}
    assert not observe(short, sides, BAND_M).whole and observe(short, sides).whole
    # its id and, without candidates, its stock at score 1
    plain = {k: v for k, v in detection(80.0).items() if k != "id"}
    o = observe({**plain, "stock": "m-train"}, sides, BAND_M)
    assert o.det_id == 0 and o.stock_scores == (("m-train", 1.0),)
    assert observe(detection(80.0, det_id=3, stock={"a": 0.7, "b": 0.3}), sides, BAND_M).stock_scores == \
        (("a", 0.7), ("b", 0.3))


def test_the_observations_medians_are_numpys():
    from estimator.tracking import _medians

    rng = np.random.default_rng(4)
    for n in (1, 2, 3, 4, 7, 30, 31):
        x = rng.normal(size=(2, 3, n)) * 10
        mask = rng.random((3, n)) < 0.6
        mask[:, 0] = True
        got = _medians(x, mask)
        for k in range(2):
            for row in range(3):
                assert got[k, row] == pytest.approx(float(np.median(x[k, row][mask[row]])), abs=1e-12)
    assert _medians(np.array([[3.0, 1.0, 9.0], [2.0, 4.0, 0.0]]), np.array([[True, True, False]] * 2)).tolist() == [2.0, 3.0]


def with_columns(det, column_m_per_px):
    """The detection's samples given image columns: one column for every ``column_m_per_px`` of chainage
    (their feet lie evenly along T2, so each end's metres per column are that)."""
    step = (det["samples"][-1]["z_m"] - det["samples"][0]["z_m"]) / (len(det["samples"]) - 1)
    per = abs(step) / column_m_per_px  # columns between neighbouring samples
    return {**det, "samples": [{**s, "u": 600.0 + k * per} for k, s in enumerate(det["samples"])]}


def test_a_band_longer_than_a_cars_by_more_than_its_ends_columns_places_no_car():
    # two cars' bands run together (their gap under a pixel far away): 30 m against a band of 18 m
    merged = observe(detection(80.0, lo=65.0, hi=95.0) | {"windows": {"length_m": 30.0}}, SIDES, BAND_M)
    assert not merged.whole and not merged.anchored and merged.s_sigma_m > BAND_M / 2 - 0.01
    # as long as a car's band with its tolerance (15 %) and a column at each end: whole, its centre the car's
    col = 0.5
    longest = (1 + 0.15) * BAND_M + 2 * col
    for length, whole in ((longest - 0.05, True), (longest + 0.05, False)):
        det = with_columns(detection(80.0, lo=80.0 - length / 2, hi=80.0 + length / 2), col)
        o = observe(det | {"windows": {"length_m": length}}, SIDES, BAND_M)
        assert o.whole == whole and o.anchored == whole, length
    # without columns (none measurable) the tolerance is the 15 % alone
    plain = detection(80.0, lo=80.0 - (longest - 0.05) / 2, hi=80.0 + (longest - 0.05) / 2)
    assert not observe(plain | {"windows": {"length_m": longest - 0.05}}, SIDES, BAND_M).whole


def test_a_whole_bands_centre_sigma_holds_a_quarter_of_its_end_columns():
    det = detection(80.0)
    sharp = observe(with_columns(det, 0.01), SIDES, BAND_M).s_sigma_m
    coarse = observe(with_columns(det, 2.0), SIDES, BAND_M).s_sigma_m
    # each end to half a column: the centre to a quarter of the two ends' columns in quadrature
    assert coarse**2 - sharp**2 == pytest.approx((np.hypot(2.0, 2.0) / 4) ** 2 - (np.hypot(0.01, 0.01) / 4) ** 2, rel=1e-6)


def test_a_band_seen_at_both_ends_whose_windows_length_is_not_measured_is_whole_from_its_feet():
    # the windows' length not measured (a pillar hid the middle of the band, its windows ran together) but both
    # ends are a car's
    o = observe(detection(80.0, lo=71.0, hi=89.0), SIDES, BAND_M)
    assert o.whole and o.anchored and o.s_m == pytest.approx(80.0, abs=0.05)
    assert o.s_sigma_m == pytest.approx(observe(detection(80.0), SIDES, BAND_M).s_sigma_m)  # as a band seen whole
    # a part of a car (8 m seen, neither end cut): anywhere along it
    part = observe(detection(80.0, lo=76.0, hi=84.0), SIDES, BAND_M)
    assert not part.whole and not part.anchored and part.s_sigma_m > BAND_M / 2 - 0.01


def test_bands_that_place_no_car_confirm_no_track():
    tr = Tracker()
    for k in range(6):  # a part of a car, neither end cut, seen frame after frame: a track, never confirmed
        (t,) = tr.update(k / FPS, [observe(detection(80.0, lo=76.0, hi=84.0), SIDES, BAND_M)])
        assert not t.confirmed and t.placed == [] and len(t.hits) == k + 1
    (t,) = tr.update(6 / FPS, [observe(detection(80.0), SIDES, BAND_M)])  # a whole band: one placing hit
    for k in range(7, 12):  # parts of it after that update it but confirm nothing
        (t,) = tr.update(k / FPS, [observe(detection(80.0, lo=76.0, hi=84.0), SIDES, BAND_M)])
        assert not t.confirmed and t.detection == 0
    for k in range(12, 15):  # three more whole bands within confirm_frames: confirmed
        (t,) = tr.update(k / FPS, [observe(detection(80.0), SIDES, BAND_M)])
    assert t.confirmed and len(t.hits) == 15 and len(t.placed) == 4


def test_a_whole_band_shorter_than_its_cars_has_its_centre_anywhere_within_half_the_shortfall():
    # 16.8 m of an 18 m band seen, both ends a window's edge: which end lost the 1.2 m is unknown
    length = 16.8
    short = observe(detection(80.0, lo=80.0 - length / 2, hi=80.0 + length / 2) | {"windows": {"length_m": length}},
                    SIDES, BAND_M)
    full = observe(detection(80.0), SIDES, BAND_M)
    assert short.whole and short.s_m == pytest.approx(80.0, abs=0.05)
    # the miss at one end, the other or split: the centre uniform within half of it
    assert short.s_sigma_m**2 - full.s_sigma_m**2 == pytest.approx((BAND_M - length) ** 2 / 12, rel=0.02)


def test_the_trackers_prediction_is_the_motion_models():
    from estimator.tracking import CarTrack, predicted

    t = CarTrack(1, "T2", np.array([50.0, -8.0]), np.array([[0.3, 0.1], [0.1, 0.2]]), 1.5, 0.01, 0.0, [4, 5])
    tr = Tracker(TrackerSettings(accel_std_mps2=0.7))
    tr.tracks = [t]
    want = predicted(t, 0.4, 0.7)
    tr._predict(0.4)
    assert t.x.tolist() == pytest.approx(want.x.tolist()) and t.P.ravel().tolist() == pytest.approx(want.P.ravel().tolist())


def test_a_bands_track_probabilities_and_sigmas_are_its_sides_misses_written_out():
    from estimator.plausibility import BODY_SWAY_M
    from estimator.tracking import observe_all

    # a whole band on T2 at 191-209 m (beyond the crossover's end at 117 m: T1 and T2 may hold it), its side
    # 1.55 m towards T1 from T2's centre line (ground y = -2.45), each sample's range sigma 1 % of its range;
    # a body 1.4 m half wide (its sigma 0.05): its side misses T2's by 0.15 m and T1's (the camera's own track,
    # 2.45 m away) by 1.05 m
    det = detection(200.0, det_id=7) | {"windows": {"length_m": BAND_M}}
    (o,) = observe_all([det], SIDES, [(BAND_M, 1.4, 0.05)])
    x = np.linspace(191.0, 209.0, 30) - SIDES.camera.x_m
    y = -2.45 - SIDES.camera.y_m
    r = np.hypot(x, y)
    # across both (straight, along ground x) tracks: |ray . normal| = |y| / r; along them x / r
    yaw = SIDES.yaw_std_rad
    sigma = np.sqrt(np.median(0.01 * r * abs(y) / r) ** 2 + np.median(yaw * r * x / r) ** 2 + SIDES.lateral_std_m**2
                    + 0.05**2 + BODY_SWAY_M**2)
    ll = {"T1": -0.5 * (1.05 / sigma) ** 2, "T2": -0.5 * (0.15 / sigma) ** 2}
    p_t2 = 1.0 / (1.0 + np.exp(ll["T1"] - ll["T2"]))
    assert o.det_id == 7 and o.track_id == "T2" and o.whole and o.anchored
    assert dict(o.track_probabilities) == {"T1": round(1 - p_t2, 4), "T2": round(p_t2, 4)}
    assert dict(o.chainages) == pytest.approx({"T1": 200.0, "T2": 200.0})
    # the centre: the feet's midpoint; its sigma the range's along the track and the yaw's across, the ends' 0.15 m
    s_sigma = np.sqrt(np.median(0.01 * r * x / r) ** 2 + (yaw * np.median(r * abs(y) / r)) ** 2 + 0.15**2)
    lat_sigma = np.sqrt(np.median(0.01 * r * abs(y) / r) ** 2 + SIDES.lateral_std_m**2 + np.median(yaw * r * x / r) ** 2)
    assert o.s_m == pytest.approx(200.0) and o.s_sigma_m == pytest.approx(s_sigma, rel=1e-9)
    # its shared part: the range's and the yaw's, not the ends' (a frame's own)
    shared = np.sqrt(np.median(0.01 * r * x / r) ** 2 + (yaw * np.median(r * abs(y) / r)) ** 2)
    assert o.s_shared_sigma_m == pytest.approx(shared, rel=1e-9) and o.s_shared_sigma_m < o.s_sigma_m
    assert o.lateral_m == pytest.approx(1.55) and o.lateral_sigma_m == pytest.approx(lat_sigma, rel=1e-9)


def test_a_frames_bands_observed_together_are_each_as_observed_alone():
    from estimator.tracking import ANY_BODY, observe_all

    dets = [detection(600.0, det_id=1),  # beyond every track's ends: none
            with_columns(detection(120.0, n=20, det_id=2), 0.8) | {"windows": {"length_m": BAND_M + 1.0}},
            in_columns(detection(80.0, lo=75.0, det_id=3), ["right"]),
            detection(95.0, lo=92.0, hi=98.0, det_id=4),  # a part of a car: anywhere along it
            detection(60.0, det_id=5, stock={"a": 0.6, "b": 0.4})]
    bodies = [(BAND_M, *ANY_BODY), (BAND_M, 1.4, 0.02), (BAND_M, *ANY_BODY), (None, 1.5, 0.1), (BAND_M, 1.4, 0.02)]
    together = observe_all(dets, SIDES, bodies)
    alone = [observe_all([d], SIDES, [b])[0] for d, b in zip(dets, bodies)]
    assert together[0] is None and alone[0] is None and all(o is not None for o in together[1:])
    for t, a in zip(together[1:], alone[1:]):
        assert (t.det_id, t.track_id, t.whole, t.anchored, t.stock_scores) == \
            (a.det_id, a.track_id, a.whole, a.anchored, a.stock_scores)
        assert [t.s_m, t.s_sigma_m, t.lateral_m, t.lateral_sigma_m] == \
            pytest.approx([a.s_m, a.s_sigma_m, a.lateral_m, a.lateral_sigma_m], rel=1e-12)
        assert t.track_probabilities == a.track_probabilities
        assert dict(t.chainages) == pytest.approx(dict(a.chainages), rel=1e-12)
    assert [o.det_id for o in together[1:]] == [2, 3, 4, 5] and together[2].s_m == pytest.approx(80.0, abs=0.05)


def test_a_snapshot_is_the_track_as_it_was():
    from estimator.tracking import CarTrack, snapshot

    t = CarTrack(1, "T2", np.array([50.0, -8.0]), np.array([[0.3, 0.1], [0.1, 0.2]]), 1.5, 0.01, 2.0, [4, 5], [5],
                 stock_loglik={"a": -1.0}, line_track_loglik={"T2": -0.5}, confirmed=True, detection=3)
    s = snapshot(t)
    t.x[0], t.P[0, 0] = 0.0, 9.0
    t.hits.append(6)
    t.placed.append(6)
    t.stock_loglik["a"], t.line_track_loglik["T2"] = 0.0, 0.0
    assert s.x.tolist() == [50.0, -8.0] and s.P.tolist() == [[0.3, 0.1], [0.1, 0.2]]
    assert s.hits == [4, 5] and s.placed == [5] and s.stock_loglik == {"a": -1.0} and s.line_track_loglik == {"T2": -0.5}
    assert (s.track_id, s.line_track, s.lateral_m, s.lateral_var, s.last_seen_s, s.confirmed, s.detection) == \
        (1, "T2", 1.5, 0.01, 2.0, True, 3)


def test_an_observation_does_not_depend_on_where_the_ground_frame_is_put():
    import dataclasses

    from calib.track_geometry import CameraOnTrack, TrackPath
    from estimator.tracking import observe_all

    # the line and the camera turned by 35 deg and moved: a detection (level frame, camera-relative) is the same
    # observation (chainages, offsets, sigmas, probabilities), through the crossover's arcs too
    a, t = np.radians(35.0), np.array([120.0, -40.0])
    rot = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])

    def moved(p: TrackPath) -> TrackPath:
        x0, y0 = rot @ np.array([p.x0_m, p.y0_m]) + t
        return TrackPath(float(x0), float(y0), p.heading0_rad + a, p.chainage0_m, p.pieces)
    cx, cy = rot @ np.array([SIDES.camera.x_m, SIDES.camera.y_m]) + t
    turned = dataclasses.replace(SIDES, camera=CameraOnTrack(float(cx), float(cy), SIDES.camera.heading_rad + a),
                                 tracks=tuple((k, moved(p)) for k, p in SIDES.tracks))
    dets = [detection(80.0, det_id=1), detection(100.0, lo=94.0, hi=99.0, det_id=2),
            in_columns(detection(80.0, lo=75.0, det_id=3), ["right"]), with_columns(detection(200.0, det_id=4), 0.6)]
    bodies = [(BAND_M, 1.4, 0.05)] * len(dets)
    for here, there in zip(observe_all(dets, SIDES, bodies), observe_all(dets, turned, bodies)):
        assert (here.track_id, here.whole, here.anchored) == (there.track_id, there.whole, there.anchored)
        assert [here.s_m, here.s_sigma_m, here.lateral_m, here.lateral_sigma_m] == \
            pytest.approx([there.s_m, there.s_sigma_m, there.lateral_m, there.lateral_sigma_m], rel=1e-6, abs=1e-6)
        assert dict(here.track_probabilities) == pytest.approx(dict(there.track_probabilities), abs=2e-4)
        assert dict(here.chainages) == pytest.approx(dict(there.chainages), abs=1e-5)


def obs_at(s_m, s_sigma_m=0.5, det_id=0, anchored=True, lateral_sigma_m=0.2):
    """An observation on T2 made directly (its numbers chosen, not ranged)."""
    return Observation(det_id, "T2", s_m, s_sigma_m, 1.55, lateral_sigma_m, True, (), (("T2", 1.0),), (("T2", s_m),),
                       anchored)


def test_a_new_track_starts_at_its_observation_with_an_unknown_speed_and_counts_its_frames():
    tr = Tracker()
    (t,) = tr.update(0.0, [obs_at(80.0, 0.5, det_id=4, lateral_sigma_m=0.2)])
    s = tr.settings
    assert t.track_id == 0 and t.detection == 4 and t.x.tolist() == [80.0, 0.0]
    assert t.P.tolist() == [[0.25, 0.0], [0.0, s.initial_speed_std_mps**2]] and t.lateral_var == pytest.approx(0.04)
    assert t.hits == [0] and t.placed == [0]
    for k in (1, 2):
        (t,) = tr.update(k * 0.1, [obs_at(80.0, det_id=k)])
    assert t.hits == [0, 1, 2] and t.placed == [0, 1, 2] and t.confirmed
    # the next track is the next id; one from a band that places no car has no placing hit
    tracks = tr.update(0.3, [obs_at(80.0), obs_at(150.0, anchored=False), obs_at(250.0)])
    assert [x.track_id for x in tracks] == [0, 1, 2] and tracks[1].placed == [] and tracks[1].hits == [3]


def test_an_observation_joins_a_track_within_its_gate_of_their_combined_sigma_and_starts_one_beyond():
    s = TrackerSettings()
    for offset_sigmas, joins in ((s.gate_sigmas - 0.05, True), (s.gate_sigmas + 0.05, False), (4.5, False)):
        tr = Tracker(s)
        (t,) = tr.update(0.0, [obs_at(80.0, 1.0)])
        t.P = np.array([[1.0, 0.9], [0.9, 4.0]])  # off-diagonal and speed terms unlike the chainage's
        combined = np.sqrt(1.0 + 2.0**2)  # the track's chainage variance and the observation's
        tracks = tr.update(0.0, [obs_at(80.0 + offset_sigmas * combined, 2.0)])
        assert (len(tracks) == 1) == joins, offset_sigmas


def test_a_track_unseen_for_exactly_its_limit_lives_and_one_a_moment_longer_ends():
    s = TrackerSettings()
    tr = Tracker(s)
    tr.update(0.0, [obs_at(80.0)])
    assert len(tr.update(s.max_unseen_s, [])) == 1
    assert tr.update(s.max_unseen_s + 1e-6, []) == []


def test_two_tracks_become_one_with_both_their_hits_and_placing_hits():
    tr = Tracker()
    tr.update(0.0, [obs_at(80.0, det_id=0)])  # track 0 seen in frames 0 and 2, track 1 in frame 1
    tr.update(0.1, [obs_at(95.0, det_id=1)])
    a, b = tr.tracks
    b.x = a.x.copy() + np.array([1.0, 0.0])  # the second drifts onto the first's car
    (t,) = tr.update(0.2, [obs_at(80.0, det_id=0)])
    assert t.track_id == 0 and t.hits == [0, 1, 2] and t.placed == [0, 1, 2]


def test_a_band_of_one_sample_or_none_gives_a_finite_observation_or_none():
    from estimator.tracking import ANY_BODY, observe_all

    one = with_columns(detection(80.0, n=2), 0.5)
    one = {**one, "samples": one["samples"][:1], "windows": {}}
    empty = {"id": 9, "samples": []}
    got = observe_all([empty, one, detection(80.0, det_id=2)], SIDES, [(BAND_M, *ANY_BODY)] * 3)
    assert got[0] is None and got[2] is not None and got[2].det_id == 2
    assert got[1] is not None and np.isfinite([got[1].s_m, got[1].s_sigma_m, got[1].lateral_sigma_m]).all()
    # with no band length known, a part of a car is as the pipeline measured it: not whole without its length
    part = observe(detection(80.0, lo=76.0, hi=84.0), SIDES, None)
    assert not part.whole and part.anchored


def test_track_errors_measure_from_the_camera_skip_frames_without_results_and_pair_only_placing_bands():
    from estimator.evaluate import track_errors, track_scores

    # the camera train at chainage 30: a car centred at 70 is 40 m off (not far), one at 80 is 50 m off (far)
    truth, results = [], []
    for k in range(6):
        truth.append({"file": f"f{k}.jpg", "time_s": 2.0 + k, "camera_chainage_m": 30.0, "scene": {"n_cars": 2},
                      "trains": [{"line_track": "T2", "front_chainage_m": 91.0, "rear_chainage_m": 59.0,
                                  "speed_mps": 0.0, "car_centres_m": [80.0, 70.0]}]})
        if k == 0:
            continue  # no results for the first frame
        tracks = [{"id": 9, "confirmed": True, "line_track": "T1", "chainage_m": 80.0, "speed_mps": 0.0,
                   "chainage_sigma_m": 1.0, "detection": None},  # on another line track: not scored
                  {"id": 1, "confirmed": True, "line_track": "T2", "chainage_m": 80.5, "speed_mps": 0.1,
                   "chainage_sigma_m": 0.5, "detection": 3},
                  {"id": 2, "confirmed": True, "line_track": "T2", "chainage_m": 70.2, "speed_mps": 0.0,
                   "chainage_sigma_m": 0.5, "detection": 4}]
        dets = [{"id": 3, "observation": {"line_track": "T2", "chainage_m": 81.0, "anchored": k % 2 == 1}},
                {"id": 4, "observation": {"line_track": "T2", "chainage_m": 71.0, "anchored": True}}]
        results.append({"source": f"f{k}.jpg", "tracks": tracks, "detections": dets})
    e = track_errors(truth, results)
    assert e.matched == 10 and e.chainage == pytest.approx([0.5] * 5)  # only the far car's, 5 frames
    # paired only where its band placed the car (frames 1, 3, 5); the near car's frames are not far
    assert np.allclose(e.paired, [(0.5, 1.0)] * 3) and len(e.paired) == 3
    sc = track_scores(truth, results)
    assert sc["cars"] == 2 and sc["id_switches"] == 0 and sc["speed_samples"] == 10


def test_track_errors_take_each_car_on_its_own_line_track_with_its_speed_and_distance_on_a_crossover():
    from estimator.evaluate import track_errors, track_scores

    # a train over two tracks: car 0 on X1 at 40 m (62 m from the camera, backing at +2 m/s along X1), car 1 on T2
    # at 140 m (140 m off, -2 m/s along T2); the chainages alone would call car 0 near (40 m from the camera's 0)
    cars = [{"line_track": "X1", "centre_chainage_m": 40.0, "speed_mps": 2.0, "distance_m": 62.0},
            {"line_track": "T2", "centre_chainage_m": 140.0, "speed_mps": -2.0, "distance_m": 140.0}]
    truth = [{"file": "f0.jpg", "time_s": 3.0, "camera_chainage_m": 0.0, "trains": [{"line_track": "X1", "cars": cars}]}]
    tracks = [{"id": 1, "confirmed": True, "line_track": "X1", "chainage_m": 41.0, "speed_mps": 2.5,
               "chainage_sigma_m": 0.5, "detection": None},
              {"id": 2, "confirmed": True, "line_track": "T2", "chainage_m": 139.0, "speed_mps": -1.0,
               "chainage_sigma_m": 0.5, "detection": None},
              {"id": 3, "confirmed": True, "line_track": "T2", "chainage_m": 40.0, "speed_mps": 0.0,  # on T2 at 40: no car
               "chainage_sigma_m": 0.5, "detection": None}]
    tracks[0]["train"], tracks[1]["train"], tracks[2]["train"] = 5, 6, 7  # (track 3 matches no car: not counted)
    e = track_errors(truth, [{"source": "f0.jpg", "tracks": tracks, "detections": []}])
    assert e.ids == {(0, 0): {1}, (0, 1): {2}} and e.matched == 2 and e.train_ids == {0: {5, 6}}
    assert track_scores(truth, runs=[e])["train_id_switches"] == 1
    assert e.chainage == pytest.approx([1.0, -1.0]) and e.speed == pytest.approx([0.5, 1.0])


def test_a_train_id_holding_cars_of_two_true_trains_is_a_merge():
    from estimator.evaluate import track_errors, track_scores

    # two trains on T2, one car each (at 100 m and 160 m); frame 0: each its own train id; frame 1: one id for both
    truth = [{"file": f"f{k}.jpg", "time_s": 2.0 + k, "camera_chainage_m": 0.0,
              "trains": [{"line_track": "T2", "cars": [{"line_track": "T2", "centre_chainage_m": c, "speed_mps": -8.0,
                                                          "distance_m": c}]} for c in (100.0, 160.0)]}
             for k in range(2)]

    def track(tid, s, train):
        return {"id": tid, "confirmed": True, "line_track": "T2", "chainage_m": s, "speed_mps": -8.0,
                "chainage_sigma_m": 0.5, "detection": None, "train": train}
    results = [{"source": "f0.jpg", "tracks": [track(1, 100.0, 0), track(2, 160.0, 1)], "detections": []},
               {"source": "f1.jpg", "tracks": [track(1, 100.0, 0), track(2, 160.0, 0)], "detections": []}]
    e = track_errors(truth, results)
    assert e.true_trains == {0: {0, 1}, 1: {1}} and e.train_ids == {0: {0}, 1: {0, 1}}
    sc = track_scores(truth, runs=[e])
    assert sc["train_merges"] == 1 and sc["train_id_switches"] == 1
    sc = track_scores(truth, results[:1])  # kept apart: neither
    assert sc["train_merges"] == 0 and sc["train_id_switches"] == 0


def test_a_car_running_off_the_crossovers_end_goes_on_along_the_track_it_joins_with_its_id():
    from calib.config.files import load_line

    line = load_line(LINE).model
    joins = {(j.track_id, j.beyond): j for j in line.joins()}
    paths = {t.track_id: t.path() for t in line.tracks}
    # X1's end meets T2 at W2 (117.05 m), both running +x; X1's start meets T1 at W1 (60 m): off X1's start
    # (decreasing X1) a car runs towards decreasing T1
    end, start = joins["X1", 1.0], joins["X1", -1.0]
    assert (end.onto, end.onto_chainage_m, end.direction) == ("T2", pytest.approx(117.0464), 1.0)
    assert (start.onto, start.onto_chainage_m, start.direction) == ("T1", 60.0, -1.0)
    # where the carried car is, is where running on along the branch's last piece puts it (a 190 m arc: 1 m on
    # bends off the straight by 1 / (2 * 190) m)
    for j, s, v in ((end, X1_END + 1.0, 5.0), (start, -1.0, -5.0)):
        (s2, v2) = j.carry(s, v)
        x, y, _ = paths["X1"].pose(s)
        x2, y2, _ = paths[j.onto].pose(s2)
        assert np.hypot(x - x2, y - y2) < 0.004 and v2 == pytest.approx(5.0 if j is end else -5.0)
    assert end.carry(X1_END - 0.01, 5.0) is None and start.carry(0.01, -5.0) is None
    # a tracked car on X1 running off its end: the same track, now on T2, its evidence for X1 now T2's
    tr = Tracker(joins=line.joins())
    x1 = Observation(0, "X1", X1_END - 2.0, 0.5, 1.55, 0.2, True, (), (("X1", 0.9), ("T2", 0.1)),
                     (("X1", X1_END - 2.0),), True)
    for k in range(3):
        tr.update(k * 0.1, [replace(x1, s_m=X1_END - 2.0 + k * 0.5, chainages=(("X1", X1_END - 2.0 + k * 0.5),))])
    (t,) = tr.tracks
    assert t.line_track == "X1" and t.x[1] == pytest.approx(5.0, abs=0.5)
    P, (s0, v0), tid = t.P.copy(), t.x.tolist(), t.track_id
    (t2,) = tr.update(1.0, [])  # 0.8 s on at about 5 m/s: some 3 m past X1's end
    assert t2.track_id == tid and t2.line_track == "T2"
    assert t2.x.tolist() == pytest.approx([117.0464 + (s0 + 0.8 * v0 - X1_END), v0], abs=1e-3)
    assert max(t2.line_track_probabilities(), key=t2.line_track_probabilities().get) == "T2"
    assert np.all(np.diag(t2.P) >= np.diag(P))  # (carried, then grown by 0.7 s of process noise)
    # without the line's joins the track stays on X1, beyond its end
    tr = Tracker()
    for k in range(3):
        tr.update(k * 0.1, [replace(x1, s_m=X1_END - 2.0 + k * 0.5, chainages=(("X1", X1_END - 2.0 + k * 0.5),))])
    assert tr.update(1.0, [])[0].line_track == "X1"


def test_a_car_carried_onto_a_track_laid_the_other_way_turns_its_speed_and_its_sides_offset():
    from calib.track_geometry import Join
    from estimator.tracking import CarTrack, run_on

    # a branch B whose end (100 m) meets track M at 40 m, M's chainage running against the branch's there
    j = Join("B", 100.0, 1.0, "M", 40.0, -1.0)
    t = CarTrack(3, "B", np.array([101.5, 6.0]), np.array([[0.3, 0.1], [0.1, 0.5]]), 1.6, 0.01, 0.0, [0, 1, 2],
                 line_track_loglik={"B": -0.1, "X": -5.0})
    assert run_on(t, (Join("X", 0.0, -1.0, "M", 0.0, 1.0), j))
    # 1.5 m past B's end is 1.5 m down M's chainage, moving down it; left of M's direction is right of B's
    assert (t.line_track, t.x.tolist(), t.lateral_m) == ("M", [38.5, -6.0], -1.6)
    assert t.P.tolist() == [[0.3, 0.1], [0.1, 0.5]]
    floor = 3 * float(np.log(1e-3))
    assert t.line_track_loglik == {"B": floor, "M": -0.1, "X": -5.0}
    # a car short of the end, or on another track, stays
    u = CarTrack(4, "B", np.array([99.0, 6.0]), np.eye(2), 1.6, 0.01, 0.0, [0])
    assert not run_on(u, (j,)) and u.line_track == "B" and u.lateral_m == 1.6


def test_a_tracks_chainage_sigma_never_falls_under_its_observations_shared_part_as_its_gain_weighed_them():
    from estimator.tracking import predicted, track_range

    # a standing car seen 40 times to 0.5 m a frame, 0.3 m of it its range's scale (the same every frame): the
    # filter's own sigma falls to 0.16 m (its process noise keeps it from 0.5 / sqrt(40)), the track's stays 0.3 m
    tr = Tracker()
    for k in range(40):
        (t,) = tr.update(k / 25, [replace(obs_at(100.0, 0.5), s_shared_sigma_m=0.3)])
    assert np.sqrt(t.P[0, 0]) < 0.2 and t.chainage_var() == pytest.approx(0.09)
    assert t.state()["chainage_sigma_m"] == pytest.approx(0.3)
    # an observation with less shared error moves the shared part by the gain it gets, no more: the estimate
    # still holds the earlier frames' error (K = P / (P + 0.25) of the prediction); one with more raises it to
    # its own at once (the range scale's error where the car is now)
    prior = predicted(t, 1 / 25)
    gain = prior.P[0, 0] / (prior.P[0, 0] + 0.25)
    (t,) = tr.update(40 / 25, [replace(obs_at(100.0, 0.5), s_shared_sigma_m=0.01)])
    assert np.sqrt(t.shared_var) == pytest.approx((1 - gain) * 0.3 + gain * 0.01) and 0.2 < np.sqrt(t.shared_var) < 0.3
    (t,) = tr.update(41 / 25, [replace(obs_at(100.0, 0.5), s_shared_sigma_m=0.45)])
    assert np.sqrt(t.shared_var) == pytest.approx(0.45)
    # 60 frames with a 3 m shared error, then a band that places no car (11 m sigma, 0.5 m shared): the
    # estimate barely moves and its shared error stays near 3 m, not 0.5
    tr = Tracker()
    for k in range(60):
        (t,) = tr.update(k / 25, [replace(obs_at(100.0, 1.0), s_shared_sigma_m=3.0)])
    (t,) = tr.update(60 / 25, [replace(obs_at(100.0, 11.0, anchored=False), s_shared_sigma_m=0.5)])
    assert 2.95 < t.state()["chainage_sigma_m"] <= 3.0
    # a new track starts with its observation's; a car's range uses it (its sigma along the track)
    (t,) = Tracker().update(0.0, [replace(obs_at(100.0, 0.5), s_shared_sigma_m=0.7)])
    assert t.shared_var == pytest.approx(0.49) and t.chainage_var() == pytest.approx(0.49)
    r, sigma = track_range(t, SIDES)
    r0, sigma0 = track_range(replace(t, shared_var=0.0), SIDES)
    assert r == r0 and sigma > sigma0 * 1.2  # (the range runs nearly along the track there: most of it counts)


def test_two_tracks_merged_keep_the_shared_error_of_the_one_seen_last():
    tr = Tracker()
    a = tr.update(0.0, [replace(obs_at(100.0, 0.5), s_shared_sigma_m=0.2)])[0]
    b = replace(a, track_id=99, x=np.array([101.0, 0.0]), last_seen_s=0.04, shared_var=1.0, hits=[1], placed=[1])
    tr.tracks.append(b)
    tr._merge_duplicates()
    (t,) = tr.tracks
    assert t.track_id == a.track_id and t.shared_var == 1.0


def test_a_detections_observation_in_its_record_carries_its_shared_sigma_and_validates():
    import estimator.records as records
    from estimator.records import problems
    from estimator.runner import mark_observed

    dets = [{"id": 3}, {"id": 4, "observation": {"stale": True}}]
    mark_observed(dets, [replace(obs_at(81.23456, 0.5, det_id=3), s_shared_sigma_m=0.31234)])
    assert dets[0]["observation"] == {"line_track": "T2", "chainage_m": 81.235, "chainage_sigma_m": 0.5,
                                      "chainage_shared_sigma_m": 0.312, "whole": True, "anchored": True}
    assert "observation" not in dets[1]  # no observation this frame: none kept from before
    schema = records._DETECTION["properties"]["observation"]  # the records' schema for it: valid, and strict
    assert problems(dets[0]["observation"], schema) == []
    assert problems({**dets[0]["observation"], "chainage_shared_sigma_m": -0.1}, schema)
