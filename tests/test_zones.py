"""Zone decisions (estimator.zones): occupied, clear or unknown, failing safe.

The camera stands on T1 of the example line (T2 4 m to its right); its train config's rig pitched
5 deg down sees bands from about 45 m to 100 m. Zones are made here on T2 where that view holds them
whole, and the example line's own zones are judged as the line lays them out.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from calib.config.files import load_line
from calib.config.schema import Mounting
from estimator.bandgeometry import Calibration
from estimator.tracking import CarTrack
from estimator.train_setup import track_sides_of
from calib.track_geometry import band_polygon as interval_polygon
from estimator.zones import ZoneDecider, ZoneSettings, ZoneSpec, ZoneView
from sim.rig import default_rig

LINE = Path(__file__).parents[1] / "fleet_configs/lines/turnout-example.yaml"
SIDES, _ = track_sides_of(LINE, "T1:0", Mounting())
PATHS = dict(SIDES.tracks)
RIG = default_rig(5.0)
CAL = Calibration(RIG.camera, RIG.pitch_rad, RIG.roll_rad)
CAR_M, HALF_W = 22.0, 1.55
BOTTOM_M, HEIGHT_M = 1.85, 0.793


def view(spec, sides=SIDES, occluders=(), settings=ZoneSettings(), cal=CAL):
    return ZoneView.build(spec, sides, cal, RIG.height_above_rail_m, BOTTOM_M, HEIGHT_M, HALF_W, occluders, settings)


def t2_zone(a=60.0, b=75.0, zid="Z"):
    return ZoneSpec(zid, interval_polygon(PATHS["T2"], a, b, 1.9))


def car(s, sigma=0.3, v=0.0, confirmed=True, tid=1, line_track="T2"):
    return CarTrack(tid, line_track, np.array([s, v]), np.diag([sigma**2, 0.2**2]), 1.55, 0.01, 0.0, [0, 1, 2],
                    confirmed=confirmed, line_track_loglik={line_track: 0.0})


def decider(views, shown=("dark",), settings=ZoneSettings(), sides=SIDES):
    return ZoneDecider(views, sides, CAR_M, HALF_W, shown, settings)


DARK = {"light": "dark", "glare": False, "saturated_share": 0.0}


def test_an_interval_zone_is_the_band_either_side_of_its_tracks_centre_line():
    poly = interval_polygon(PATHS["T2"], 60.0, 75.0, 1.9)
    from calib.track_geometry import point_in_polygon
    x = np.array([60.5, 74.5, 67.0, 67.0, 59.5, 75.5, 67.0])
    y = np.array([-4.0, -4.0, -4.0 + 1.85, -4.0 - 1.85, -4.0, -4.0, -4.0 + 1.95])
    assert point_in_polygon(x, y, poly).tolist() == [True, True, True, True, False, False, False]


def test_a_zone_the_camera_sees_whole_is_cleared_after_its_frames_in_a_row_and_only_then():
    v = view(t2_zone())
    assert v.static_reason is None and set(v.intervals) == {"T2", "X1"}
    # a body on T2 overlaps it where the zone is (the interval is the zone's own, to the 0.5 m samples) ...
    (a, b), = v.intervals["T2"]
    assert a == pytest.approx(60.0, abs=0.5) and b == pytest.approx(75.0, abs=0.5)
    # ... and one on the crossover fouls its far end: X1 leaves T1 (y = 0) at x = 60 on a 190 m curve, y = -s^2/380,
    # and a body's right side (1.55 m off, along the normal: times cos(s / 190)) passes the zone's edge
    # (y = -4 + 1.9) at s^2 / 380 + 1.55 cos(s / 190) = 2.1, s = 14.52 m: the first 0.5 m sample past it, to x = 75
    (a, b), = v.intervals["X1"]
    s_cross = 14.52
    assert s_cross**2 / 380 + 1.55 * np.cos(s_cross / 190) == pytest.approx(2.1, abs=1e-3)
    assert a == np.ceil(s_cross / 0.5) * 0.5 and b == pytest.approx(15.0, abs=0.5)
    d = decider([v])
    states = [d.decide(k / 25, [], DARK)[0] for k in range(4)]
    assert [s["state"] for s in states] == ["unknown", "unknown", "clear", "clear"]
    assert states[0]["reason"] == "seen clear in 1 of the 3 frames in a row that clear it"


def test_a_confirmed_car_in_the_zone_occupies_it_at_once_with_its_evidence():
    d = decider([view(t2_zone())])
    for k in range(3):
        d.decide(k / 25, [], DARK)
    z = d.decide(0.2, [car(70.0)], DARK)[0]
    assert z["state"] == "occupied" and z["track"] == 1 and z["probability"] == pytest.approx(1.0, abs=1e-4)
    assert "train" not in z  # (a car of no known train)
    in_train = car(70.0)
    in_train.train_id = 4
    assert d.decide(0.21, [in_train], DARK)[0]["train"] == 4
    assert z["distance_m"] == 0.0 and z["line_track"] == "T2"
    # and the zone stays occupied by hysteresis for two clear frames after the car has left it
    far = car(140.0)
    assert [d.decide(0.24 + k / 25, [far], DARK)[0]["state"] for k in range(3)] == ["occupied", "occupied", "clear"]


def test_the_probability_of_a_footprint_in_the_zone_is_its_chainages_mass_that_overlaps_it():
    v = view(t2_zone())
    (a, b), = v.intervals["T2"]
    rng = np.random.default_rng(0)
    for mu, sigma in ((40.0, 3.0), (48.0, 2.0), (90.0, 5.0)):
        (t, p, ev), = v.occupancy([car(mu, sigma)], PATHS, CAR_M) or [(None, 0.0, None)]
        s = rng.normal(mu, sigma, 200_000)
        want = np.mean((s + CAR_M / 2 >= a) & (s - CAR_M / 2 <= b))
        assert p == pytest.approx(want, abs=0.005)
    # the nearest end's distance and the time to reach the zone, closing at 5 m/s
    (_, _, ev), = v.occupancy([car(30.0, 1.0, v=5.0)], PATHS, CAR_M)
    assert ev["distance_m"] == pytest.approx(a - (30.0 + CAR_M / 2), abs=0.01)
    assert ev["closing_speed_mps"] == 5.0 and ev["time_to_zone_s"] == pytest.approx(ev["distance_m"] / 5.0, abs=0.01)


def test_a_train_that_may_be_in_the_zone_makes_it_unknown_never_clear():
    d = decider([view(t2_zone())])
    for k in range(3):
        d.decide(k / 25, [], DARK)
    # tentative (not yet confirmed) in it, or confirmed near its edge with a wide sigma
    z = d.decide(0.2, [car(70.0, confirmed=False)], DARK)[0]
    assert z["state"] == "unknown" and "unconfirmed track (1) may be in it" in z["reason"]
    z = d.decide(0.24, [car(42.0, sigma=4.0)], DARK)[0]
    assert z["state"] == "unknown" and 0.01 < z["probability"] < 0.5


def test_frames_the_segmenter_is_not_shown_to_handle_or_blinded_ones_are_unknown():
    v = view(t2_zone())
    bright = {"light": "bright", "glare": False, "saturated_share": 0.0}
    day = decider([v])
    z = [day.decide(k / 25, [], bright)[0] for k in range(5)][-1]
    assert z["state"] == "unknown" and "a bright frame: the segmenter is shown to handle dark only" in z["reason"]
    both = decider([v], shown=("dark", "bright"))
    assert [both.decide(k / 25, [], bright)[0]["state"] for k in range(3)][-1] == "clear"
    glare = {"light": "dark", "glare": True, "saturated_share": 0.12}
    assert "blinded (12% of it saturated)" in decider([v]).decide(0.0, [], glare)[0]["reason"]
    late = decider([v])
    old = [late.decide(k / 25, [], DARK, age_s=0.8)[0] for k in range(4)][-1]
    assert old["state"] == "unknown" and "0.80 s old" in old["reason"]


def test_a_track_lost_inside_holds_the_zone_until_it_has_been_seen_clear_long_enough():
    s = ZoneSettings(lost_clear_s=1.0)
    d = decider([view(t2_zone())], settings=s)
    for k in range(3):
        d.decide(k / 25, [car(70.0)], DARK)
    states = [(round(k / 25, 2), d.decide(0.12 + k / 25, [], DARK)[0]) for k in range(30)]
    held = [t for t, z in states if z["state"] == "occupied"]
    assert states[0][1]["lost_track"] == 1 and "lost inside it" in states[0][1]["reason"]
    # seen clear from the first frame without it: held for 1 s (25 frames), then clear at once (3 clear frames passed)
    assert held == [round(k / 25, 2) for k in range(25)] and states[25][1]["state"] == "clear"


def test_a_tentative_track_seen_as_often_as_a_confirmation_takes_is_held_when_lost_inside_and_a_fleeting_one_is_not():
    # a body seen only as parts of a car (bands that place none) stays tentative: while it lives the zone is
    # unknown; once it is gone the zone is held occupied as for a confirmed one, not cleared three frames on
    for hits, held in (([0, 1, 2], True), ([0, 1], False)):
        d = decider([view(t2_zone())], settings=ZoneSettings(lost_clear_s=1.0))
        t = car(70.0, confirmed=False)
        t.hits = list(hits)
        assert d.decide(0.0, [t], DARK)[0]["state"] == "unknown"
        after = [d.decide(0.04 * (k + 1), [], DARK)[0] for k in range(5)]
        assert (after[-1]["state"] == "occupied" and after[0].get("lost_track") == 1) == held, hits
        assert held or after[-1]["state"] == "clear"


def test_zones_the_camera_cannot_see_whole_are_unknown_with_the_reason():
    near = view(t2_zone(5.0, 15.0))  # so near, its windows lie below the view of a camera pitched 5 deg down
    assert "out of the camera's view" in near.static_reason
    far = view(t2_zone(60.0, 75.0), settings=ZoneSettings(min_band_height_px=60.0))
    assert far.static_reason.startswith("beyond the ranging reach")
    assert "not known" in view(t2_zone(), sides=None).static_reason
    # the example line's zones from T1:0: the crossover leaves our own track ahead (seen end on there); T2 at W2
    # holds the crossover's last curve, whose tangent passes the camera (end on too); pitched 8 deg down, the
    # camera sees neither (its view ends about 45 m ahead)
    line = load_line(LINE).model
    rig8 = default_rig(8.0)
    for z in line.zones:
        spec = ZoneSpec(z.zone_id, interval_polygon(PATHS[z.track], z.from_chainage_m, z.to_chainage_m, z.half_width_m))
        assert "seen end on (under 1 deg off the track)" in view(spec).static_reason
        reason = view(spec, cal=Calibration(rig8.camera, rig8.pitch_rad, rig8.roll_rad)).static_reason
        n = len(view(spec).points)
        assert reason == f"{n} of its {n} points out of the camera's view"


def test_a_pillar_on_the_line_of_sight_hides_the_zone_behind_it():
    # the rays to the zone's near side pass y = -1.2 (a third of the way to T2's near side) about 20-25 m ahead
    v = view(t2_zone(60.0, 75.0))
    cam = np.array([SIDES.camera.x_m, SIDES.camera.y_m])
    t = 0.4
    mid = cam + t * (v.points.mean(axis=0) - cam)
    pillar = ("P9", mid + np.array([[-0.5, -0.3], [0.5, -0.3], [0.5, 0.3], [-0.5, 0.3]]), 5.0)
    assert view(t2_zone(60.0, 75.0), occluders=(pillar,)).static_reason == "part of it is hidden by the fixed occluder P9"
    low = (pillar[0], pillar[1], 1.0)  # a low wall under the windows hides nothing of them
    assert view(t2_zone(60.0, 75.0), occluders=(low,)).static_reason is None


def test_a_nearer_train_between_the_camera_and_the_zone_makes_it_unknown():
    d = decider([view(t2_zone(85.0, 95.0))])
    for k in range(3):
        d.decide(k / 25, [], DARK)
    # a car on T2 nearer than the zone (49-71 m) hides none of T2's own part of it (the rays to its near side,
    # 2.45 m right, pass 2.05 m right at 71 m), but the crossover runs through the zone too (X1 25-35 m) and
    # shows the camera its right side there, about 3.2-3.6 m right: those rays pass through the car
    v = d.views[0]
    assert set(v.intervals) == {"T2", "X1"}
    z = d.decide(0.2, [car(60.0)], DARK)[0]
    assert z["state"] == "unknown" and "hidden by the train of track 1" in z["reason"]
    # the same car on the far side of the zone hides nothing
    assert d.decide(0.24, [car(130.0)], DARK)[0]["state"] == "unknown"  # clear for 1 of 3 frames in a row
    assert d.decide(0.28, [car(130.0)], DARK)[0]["reason"].startswith("seen clear in 2 of the 3")


def test_zone_scores_count_false_clears_false_occupancy_unknowns_and_each_entrys_latency():
    from estimator.evaluate import zone_scores

    band = {"columns": [{"edges_visible": True}] * 40}  # a rangeable band in the frame
    truth_states = [(False, True), (False, True), (True, True), (True, True), (True, True), (True, True),
                    (False, True), (False, False), (True, False)]
    decided = ["clear", "unknown", "unknown", "unknown", "occupied", "occupied", "occupied", "clear", "unknown"]
    truth = [{"file": f"f{k}.jpg", "frame": k, "instances": [band] if occ else [],
              "zones": [{"zone": "Z", "occupied": occ, "visible": vis}]} for k, (occ, vis) in enumerate(truth_states)]
    results = [{"source": f"/x/f{k}.jpg", "zones": [{"zone": "Z", "state": st}]} for k, st in enumerate(decided)]
    sc = zone_scores(truth, results)
    # frame 7: clear while not visible (false clear); frame 6: occupied while empty (false occupied, 1 of 4 empty);
    # frame 1: unknown while visible and empty (1 of the 3 visible empty frames)
    assert sc["false_clear"] == 1 and sc["false_occupied"] == 1 and sc["not_occupied"] == 4
    assert sc["unknown_while_visible"] == 1 and sc["visible_empty"] == 3
    # entries: frame 2 (decided occupied 2 frames later), and frame 8 (never, within the frames given)
    assert [(e["frame"], e["latency_frames"]) for e in sc["entries"]] == [(2, 2), (8, None)]
    assert sc["entries_detected"] == 1 and sc["latency_frames_max"] == 2
    assert sc["decisions"] == {"occupied": 3, "clear": 2, "unknown": 4} and sc["zone_frames"] == 9


def test_unknown_while_visible_is_told_by_when_it_falls_warm_up_transitions_or_steady():
    from estimator.evaluate import TRANSITION_S, WARM_UP_S, zone_scores

    fps = 10.0
    # 4 s at 10 frames/s: occupied 2.0-2.5 s, visible throughout; decided unknown everywhere but at 1.5 s
    occupied = [2.0 <= k / fps <= 2.5 for k in range(40)]
    truth = [{"file": f"f{k}.jpg", "time_s": k / fps, "zones": [{"zone": "Z", "occupied": occ, "visible": True}]}
             for k, occ in enumerate(occupied)]
    results = [{"source": f"/x/f{k}.jpg", "zones": [{"zone": "Z", "state": "clear" if k == 15 else "unknown"}]}
               for k in range(40)]
    ph = zone_scores(truth, results)["unknown_while_visible_by_phase"]
    assert (WARM_UP_S, TRANSITION_S) == (1.0, 0.3)
    # warm-up: 0.0-0.9 s (10 frames); before the entry at 2.0 s: 1.7-1.9 (3); after the exit at 2.5 s: 2.6-2.8 (3);
    # steady: 1.0-1.6 and 2.9-3.9 (18 frames, 17 of them unknown: 1.5 s was clear)
    assert ph == {"warm_up": 10, "before_entry": 3, "after_exit": 3, "steady": 17, "steady_frames": 18}


def test_each_exit_from_a_visible_zone_counts_the_frames_until_it_is_decided_clear():
    from estimator.evaluate import zone_scores

    # occupied 2-3 and 7; exits at 4 (clear from 6: 2 frames) and at 8 (the run ends unknown: never)
    occupied = [False, False, True, True, False, False, False, True, False, False]
    decided = ["clear", "clear", "occupied", "occupied", "occupied", "unknown", "clear", "occupied", "unknown", "unknown"]
    truth = [{"file": f"f{k}.jpg", "frame": k, "zones": [{"zone": "Z", "occupied": occ, "visible": True}]}
             for k, occ in enumerate(occupied)]
    results = [{"source": f"/x/f{k}.jpg", "zones": [{"zone": "Z", "state": st}]} for k, st in enumerate(decided)]
    assert zone_scores(truth, results)["exits"] == [{"zone": "Z", "frame": 4, "clearing_frames": 2},
                                                    {"zone": "Z", "frame": 8, "clearing_frames": None}]
    # an exit out of view is none (nothing to clear while not wholly visible)
    hidden = [{**t, "zones": [{**t["zones"][0], "visible": k < 4}]} for k, t in enumerate(truth)]
    assert zone_scores(hidden, results)["exits"] == []


def test_segments_cross_a_polygon_where_they_pass_an_edge_and_a_body_overlaps_where_either_side_is_inside():
    from calib.track_geometry import body_in_polygon, segments_cross

    square = np.array([[10.0, -1.0], [12.0, -1.0], [12.0, 1.0], [10.0, 1.0]])
    ends = np.array([[20.0, 0.0], [20.0, 5.0], [11.0, 0.0], [5.0, 0.0], [20.0, 1.0]])
    # through it; past it above (y = 5 x / 20 is 2.5-3 there); ending inside (crosses the near edge);
    # short of it; grazing its top corner (touching counts)
    assert segments_cross([0.0, 0.0], ends, square).tolist() == [True, False, True, False, True]
    # a segment that ends on an edge, or starts on one, touches it (the segment's ends count); a small polygon
    # (edges of 0.1 m, a 1 m segment: their cross products far under 1) is crossed all the same
    assert segments_cross([0.0, 0.0], np.array([[10.0, 0.0]]), square).tolist() == [True]
    assert segments_cross([10.0, 0.0], np.array([[5.0, 0.0]]), square).tolist() == [True]
    small = np.array([[0.5, -0.05], [0.6, -0.05], [0.6, 0.05], [0.5, 0.05]])
    # more segments than a chunk takes (and than two): every one judged
    many = np.tile([[20.0, 0.0], [20.0, 5.0]], (5000, 1))
    assert segments_cross([0.0, 0.0], many, square).tolist() == [True, False] * 5000
    assert segments_cross([0.0, 0.0], np.array([[1.0, 0.0], [1.0, 0.5]]), small).tolist() == [True, False]
    # a body 1.55 m either side of T2 (y = -4) meets a polygon reaching down to y = -2.5 where its left side does
    poly = np.array([[0.0, -2.5], [50.0, -2.5], [50.0, 5.0], [0.0, 5.0]])
    assert body_in_polygon(PATHS["T2"], np.array([-10.0, 25.0, 60.0]), 1.55, poly).tolist() == [False, True, False]
    assert body_in_polygon(PATHS["T2"], np.array([25.0]), 1.0, poly).tolist() == [False]


def test_a_cars_body_in_the_zone_occupies_it_within_its_margins_it_may_and_two_metres_off_it_does_not():
    # occupied: the best estimate puts the car's body (its length) in it; the footprint that keeps it from being
    # clear is 1 m longer at each end (couplers, the centre's placing): between the two the zone is unknown
    def decided(centre_m):
        d = decider([view(t2_zone(60.0, 75.0))])
        for k in range(3):
            d.decide(k / 25, [], DARK)
        return d.decide(0.12, [car(centre_m, sigma=0.05)], DARK)[0]
    # (the zone's ends are its tracks' samples, a metre apart: to half a metre)
    assert decided(75.0 + CAR_M / 2 - 1.0)["state"] == "occupied"  # its end a metre inside
    z = decided(75.0 + CAR_M / 2 + 0.3)  # its end 0.3 m short of the zone: inside its margin
    assert z["state"] == "unknown" and "may be in it" in z["reason"] and z["probability"] > 0.5
    z = decided(75.0 + CAR_M / 2 + 2.0)
    assert z["state"] != "occupied" and "probability" not in z and "may be in it" not in (z["reason"] or "")


def test_a_track_lost_in_a_zone_the_camera_cannot_see_is_released_once_its_motion_has_taken_it_out():
    hidden = view(t2_zone(5.0, 15.0))  # below the view: never seen clear
    assert hidden.static_reason is not None
    for speed, held_s in ((10.0, (1.0, 3.0)), (0.0, None)):
        d = decider([hidden])
        for k in range(3):
            d.decide(k / 25, [car(10.0, v=speed, sigma=0.2)], DARK)
        states = [(k / 25, d.decide(0.12 + k / 25, [], DARK)[0]["state"]) for k in range(150)]
        held = [t for t, s in states if s == "occupied"]
        if held_s is None:  # standing: held for all of the 6 s
            assert len(held) == 150
        else:  # running on at 10 m/s: out of the zone (and its 12 m half footprint) after a second or two
            assert held_s[0] < max(held) + 0.04 < held_s[1] and all(s == "unknown" for t, s in states if t > max(held))


def test_a_car_lost_in_a_zone_the_camera_cannot_see_leaves_it_with_the_cars_of_its_train():
    hidden = view(t2_zone(95.0, 125.0, "far"))  # holds the crossover's last curve: seen end on from T1:0
    assert "end on" in hidden.static_reason
    # a three-car train on T2 running towards the camera at 10 m/s: its far car (100 m) is lost inside the zone while
    # its own speed is poorly known (0 +- 5 m/s); its two nearer cars (76 m and 52 m, out of the zone) are still tracked
    def cars(t):
        return [car(76.0 - 10 * t, sigma=0.3, v=-10.0, tid=2), car(52.0 - 10 * t, sigma=0.3, v=-10.0, tid=3)]
    lost = CarTrack(1, "T2", np.array([100.0, 0.0]), np.diag([0.3**2, 5.0**2]), 1.55, 0.01, 0.0, [0, 1, 2],
                    confirmed=True, line_track_loglik={"T2": 0.0})
    for alone in (False, True):
        d = decider([hidden])
        for k in range(3):
            d.decide(k / 25, [lost] + (cars(k / 25) if not alone else []), DARK)
        t0 = 3 / 25
        states = [d.decide(t0 + k / 25, cars(t0 + k / 25) if not alone else [], DARK)[0]["state"] for k in range(100)]
        held = [k for k, s in enumerate(states) if s == "occupied"]
        if not alone:
            # moving with its train it is out of the zone (95 m less its 12 m half footprint, and a sigma's margin)
            # after (100 - 83) / 10 = 1.7 s: about 43 frames after its loss; then the zone is unknown (end on)
            assert held == list(range(len(held))) and 40 <= len(held) <= 48
            assert all(s == "unknown" for s in states[len(held):])
        else:  # alone, its own speed (0 +- 5 m/s) keeps it possibly inside for all of the 4 s
            assert len(held) == 100
    # a car of its train that is itself lost later moves it no more: the one still tracked does
    d = decider([hidden])
    for k in range(3):
        d.decide(k / 25, [lost] + cars(k / 25), DARK)
    states = [d.decide(3 / 25 + k / 25, cars(3 / 25 + k / 25)[:1], DARK)[0]["state"] for k in range(100)]
    assert 40 <= states.index("unknown") <= 48 and states[states.index("unknown"):] == ["unknown"] * (100 - states.index("unknown"))


def test_a_frame_the_decisions_cannot_use_makes_every_zone_unknown_and_restarts_the_clear_count():
    d = decider([view(t2_zone()), view(t2_zone(88.0, 98.0, "Y"))])
    for k in range(4):
        d.decide(k / 25, [], DARK)
    assert [z["state"] for z in d.decide(0.16, [], DARK)] == ["clear", "clear"]
    assert d.unknown("no time") == [{"zone": "Z", "state": "unknown", "reason": "no time"},
                                    {"zone": "Y", "state": "unknown", "reason": "no time"}]
    # clear again only after three clear frames in a row
    assert [d.decide(0.2 + k / 25, [], DARK)[0]["state"] for k in range(3)] == ["unknown", "unknown", "clear"]
    # a zone holding a track lost inside stays occupied through such a frame
    for k in range(3):
        d.decide(0.4 + k / 25, [car(70.0)], DARK)
    d.decide(0.52, [], DARK)
    assert [z["state"] for z in d.unknown("no time")] == ["occupied", "unknown"]


def test_the_evidence_of_a_car_beyond_the_zone_says_how_far_and_whether_it_closes():
    v = view(t2_zone())
    (a, b), = v.intervals["T2"]
    # beyond the zone's far end, moving away (+5 m/s) and then towards it (-5 m/s)
    for speed, closing in ((5.0, -5.0), (-5.0, 5.0)):
        (_, p, ev), = v.occupancy([car(110.0, 1.0, v=speed)], PATHS, CAR_M)
        assert ev["distance_m"] == pytest.approx(110.0 - CAR_M / 2 - b, abs=0.01) and ev["distance_sigma_m"] == 1.0
        assert ev["closing_speed_mps"] == closing
        assert ev["time_to_zone_s"] == (pytest.approx(ev["distance_m"] / 5.0, abs=0.01) if closing > 0 else None)
    (_, p, ev), = v.occupancy([car(67.0, 1.0, v=3.0)], PATHS, CAR_M)  # inside: no distance, nothing to close
    assert ev == {"line_track": "T2", "distance_m": 0.0, "distance_sigma_m": 1.0, "closing_speed_mps": 0.0,
                  "time_to_zone_s": None} and p == pytest.approx(1.0)


def test_what_the_camera_cannot_see_is_said_with_its_numbers():
    near = view(t2_zone(0.0, 8.0))
    n = len(near.points)
    assert near.static_reason == f"{n} of its {n} points out of the camera's view"
    # partly in view: its windows are below the frame at 5 deg pitch short of about 12 m
    part = view(t2_zone(8.0, 25.0))
    assert part.static_reason.endswith(f"of its {len(part.points)} points out of the camera's view")
    k = int(part.static_reason.split()[0])
    assert 0 < k < len(part.points)
    reach = view(t2_zone(60.0, 75.0), settings=ZoneSettings(min_band_height_px=60.0))
    # the band's height at the zone's far end (75 m, the side 2.45 m right): 2950 px x 0.793 m / 75 m = 31 px < 60
    assert reach.static_reason == "beyond the ranging reach: a band 75 m away is under 60 px tall"
    no_h = ZoneView.build(t2_zone(), SIDES, CAL, None, BOTTOM_M, HEIGHT_M, HALF_W)
    assert no_h.static_reason == "mounting.height_above_rail_m is not set: what the camera sees of the zone is unknown"
    no_b = ZoneView.build(t2_zone(), SIDES, CAL, RIG.height_above_rail_m, None, HEIGHT_M, HALF_W)
    assert no_b.static_reason.startswith("the stock's window_bottom_above_rail_m is not set")
    empty = view(ZoneSpec("E", np.array([[10.0, 20.0], [20.0, 20.0], [20.0, 30.0], [10.0, 30.0]])))
    assert empty.static_reason == "no track of the line runs through the zone" and empty.intervals == {}
    assert "no light it is shown to handle" in decider([view(t2_zone())], shown=()).decide(0.0, [], DARK)[0]["reason"]


def test_a_tracks_occupancy_sums_its_line_tracks_each_from_its_own_chainage_there():
    from scipy.special import ndtr

    # T2 either side of switch W2 (T2 117 m, where the crossover X1 ends at its chainage 57.2): a car at T2 110 m
    # that may be on T2 (0.6) or on X1 (0.4), its centre 0.5 m sigma
    spec = ZoneSpec("W2", interval_polygon(PATHS["T2"], 92.0, 122.0, 1.9))
    v = view(spec)
    t = car(110.0, sigma=0.5, v=-3.0)
    t.line_track_loglik = {"T2": float(np.log(0.6)), "X1": float(np.log(0.4))}
    half = CAR_M / 2
    sx, sy, _ = PATHS["T2"].pose(110.0)
    mu = {"T2": 110.0, "X1": float(PATHS["X1"].nearest(sx, sy)[0])}

    def p_in(tid):
        return min(sum(float(ndtr((b + half - mu[tid]) / 0.5) - ndtr((a - half - mu[tid]) / 0.5)) for a, b in v.intervals[tid]),
                   1.0)
    assert set(v.intervals) >= {"T2", "X1"} and mu["X1"] < 57.3
    want = 0.6 * p_in("T2") + 0.4 * p_in("X1")
    cache: dict = {}
    for got in (v.occupancy([t], PATHS, CAR_M), v.occupancy([t], PATHS, CAR_M, cache), v.occupancy([t], PATHS, CAR_M, cache)):
        ((track, p, ev),) = got
        assert track is t and p == pytest.approx(min(want, 1.0), abs=1e-9)
        # the evidence is the line track's that puts it in most (T2: its probability and inside)
        assert ev["line_track"] == "T2" and ev["distance_m"] == 0.0 and ev["time_to_zone_s"] is None
    # the cache is per place: the same track moved on is worked out again
    moved = car(200.0, sigma=0.5)
    moved.line_track_loglik = dict(t.line_track_loglik)
    sx, sy, _ = PATHS["T2"].pose(200.0)
    mu = {"T2": 200.0, "X1": float(PATHS["X1"].nearest(sx, sy)[0])}
    # X1's nearest point is its end (57.2 m, inside the zone): the car lies beyond X1, not on it, and X1's 0.4
    # puts nothing in the zone (were it read at the end, the car would be in it)
    assert mu["X1"] == pytest.approx(PATHS["X1"].chainage_end_m) and p_in("X1") > 0.5
    got = v.occupancy([moved], PATHS, CAR_M, cache)
    assert p_in("T2") == 0.0 and (got == [] or got[0][1] == 0.0)


def test_the_evidence_of_a_car_outside_a_zone_is_its_nearest_ends_distance_and_its_time_to_it():
    from estimator.zones import _evidence

    # a car 11 m half long at 50 m closing at 4 m/s on a zone from 70 to 90 m (and another from 200 to 210)
    ev = _evidence(50.0, 0.34567, 4.0, 11.0, [(200.0, 210.0), (70.0, 90.0)])
    assert ev == {"distance_m": 9.0, "distance_sigma_m": 0.35, "closing_speed_mps": 4.0, "time_to_zone_s": 2.25}
    # past it, moving away (the speed towards increasing chainage): closing at minus that speed, no time
    ev = _evidence(105.0, 0.3, 1.23456, 11.0, [(70.0, 90.0)])
    assert ev == {"distance_m": 4.0, "distance_sigma_m": 0.3, "closing_speed_mps": -1.23, "time_to_zone_s": None}
    # touching the zone's start exactly: in it
    assert _evidence(59.0, 0.3, 4.0, 11.0, [(70.0, 90.0)])["distance_m"] == 0.0
    # an awkward distance rounds to 2 decimals and its time too
    ev = _evidence(50.0, 0.3, 3.0, 11.0, [(70.123456, 90.0)])
    assert ev["distance_m"] == 9.12 and ev["time_to_zone_s"] == round(9.123456 / 3.0, 2)
    # a car just short of the zone but hardly closing (0.5 m/s): still a time; standing: none
    assert _evidence(58.5, 0.3, 0.5, 11.0, [(70.0, 90.0)])["time_to_zone_s"] == 1.0
    assert _evidence(58.5, 0.3, 0.0, 11.0, [(70.0, 90.0)])["time_to_zone_s"] is None


@pytest.mark.parametrize("start_s", [0.0, 10.0])
def test_a_car_lost_on_the_crossover_runs_on_along_the_track_it_joins_and_holds_that_zone_while_there(start_s):
    # a zone on T2 from 100 to 140 m (X1 ends in it at 117.05 m), never seen clear (light the segmenter is not
    # shown to handle); a car lost on X1 at 45 m running towards W2 at 15 m/s runs off X1's end after 12.2 m,
    # then along T2: its body (and 1 m margins) leaves the zone once its centre passes 140 + 12 = 152 m, 47.2 m on
    # (3.1 s). Carried on along X1's last curve instead, it would leave X1's part of the zone (up to X1's end,
    # 57.2 m) after 57.2 + 12 - 45 = 24.2 m (1.6 s, released at about 1.9 s with its growing sigma)
    zone = view(ZoneSpec("W2-east", interval_polygon(PATHS["T2"], 100.0, 140.0, 1.9)))
    assert set(zone.intervals) >= {"T2", "X1"}
    d = decider([zone], shown=())
    for k in range(3):
        d.decide(start_s + k / 25, [car(45.0 + 15.0 * k / 25, v=15.0, sigma=0.2, line_track="X1")], DARK)
    t0 = start_s + 2 / 25
    held = [t for t in np.arange(0.04, 9.0, 0.04) if d.decide(t0 + t, [], DARK)[0]["state"] == "occupied"]
    # held past its true exit (3.1 s), released when its growing sigma no longer reaches (about 5.5 s)
    assert 3.2 < max(held) < 7.0 and len(held) == pytest.approx(max(held) / 0.04, abs=2)


def test_a_car_just_past_a_branchs_end_keeps_its_share_of_the_branch_falling_off_as_it_runs_on():
    from scipy.special import ndtr

    spec = ZoneSpec("X", interval_polygon(PATHS["X1"], 40.0, 57.2250, 1.9))  # X1's last 17 m (at W2)
    v = view(spec)
    half = CAR_M / 2
    for s_t2, want_x1 in ((118.0, None), (200.0, 0.0)):
        t = car(s_t2, sigma=0.5)
        t.line_track_loglik = {"T2": float(np.log(0.6)), "X1": float(np.log(0.4))}
        # on X1 continued past its end (heading +x there, as T2): 57.225 + (s - 117.0464)
        mu = 57.2250 + (s_t2 - 117.0464)
        p_x1 = sum(float(ndtr((b + half - mu) / 0.5) - ndtr((a - half - mu) / 0.5)) for a, b in v.intervals["X1"])
        p_t2 = sum(float(ndtr((b + half - s_t2) / 0.5) - ndtr((a - half - s_t2) / 0.5)) for a, b in v.intervals.get("T2", ()))
        got = v.occupancy([t], PATHS, CAR_M)
        p = got[0][1] if got else 0.0
        assert p == pytest.approx(min(0.6 * p_t2 + 0.4 * p_x1, 1.0), abs=1e-3)
        if want_x1 is None:
            assert p_x1 > 0.99 and p > 0.9  # half its body still on X1: its share kept
        else:
            assert p_x1 == want_x1 and p == 0.0


def test_a_car_lost_in_a_zone_the_camera_can_never_clear_and_seen_again_holds_it_unknown_not_occupied():
    # T2-at-W2 from T1:0 is never seen clear (end on): a car lost standing on X1 at 45 m is held there until a
    # track started after the loss lies within the tracker's gate (4 sigma) of its prediction, read on X1 across W2
    (spec,) = [ZoneSpec(z.zone_id, z.ground_polygon(PATHS)) for z in load_line(LINE).model.zones if z.zone_id == "T2-at-W2"]
    zone = view(spec)
    assert zone.static_reason is not None

    def run(new, v=zone, lost_at=(45.0, "X1"), conditions=DARK):
        d = decider([v])
        for k in range(3):
            d.decide(k / 25, [car(lost_at[0], sigma=0.2, line_track=lost_at[1], tid=5)], DARK)
        states = [d.decide(0.2 + k / 25, [], conditions)[0]["state"] for k in range(50)]  # 2 s unseen: held
        assert set(states) == {"occupied"}
        return [d.decide(2.2 + k / 25, [new], conditions)[0] for k in range(3)]

    # seen again on T2 at 150 m (X1 57.2 m continued: 90.2 m, 45 m on) with a 12 m sigma: inside the gate of the
    # prediction (2.1 s of 1 m/s^2: about 2.3 m sigma), the lost car holds the zone unknown (and the new
    # track's footprint may reach it), no longer held occupied
    assert [z["state"] for z in run(car(150.0, sigma=12.0, v=5.0, tid=9))] == ["unknown"] * 3
    # with an 8 m sigma that is outside the gate (4 sqrt(64 + 5.3) = 33 m < 45 m): held
    assert all(z["state"] == "occupied" and z["lost_track"] == 5 for z in run(car(150.0, sigma=8.0, v=5.0, tid=9)))
    # a track that was live at the loss (an id not above the newest then) is not one seen again: held
    assert all(z["state"] == "occupied" and z["lost_track"] == 5 for z in run(car(150.0, sigma=12.0, v=5.0, tid=3)))
    # in a zone the camera can clear, only the zone seen clear lets a lost car go (here never: light not shown)
    visible = view(t2_zone(40.0, 75.0))
    assert visible.static_reason is None
    unshown = {"light": "bright", "glare": False, "saturated_share": 0.0}
    got = run(car(95.0, sigma=10.0, v=5.0, tid=9), v=visible, lost_at=(60.0, "T2"), conditions=unshown)
    assert all(z["state"] == "occupied" and z["lost_track"] == 5 for z in got)


@pytest.mark.parametrize("at", ["T1:0", "T1:40", "T1:110"])
def test_passing_over_cars_beside_the_zones_bearings_or_beyond_it_never_changes_what_hides_it(at):
    from estimator.zones import _may_hide

    sides, _ = track_sides_of(LINE, at, Mounting())
    paths = dict(sides.tracks)
    cam = np.array([sides.camera.x_m, sides.camera.y_m])
    zones = [ZoneSpec(z.zone_id, z.ground_polygon(paths)) for z in load_line(LINE).model.zones]
    zones.append(ZoneSpec("T2-near", interval_polygon(paths["T2"], 50.0, 80.0, 1.9)))
    skipped = hiding = 0
    for spec in zones:
        v = view(spec, sides=sides)
        if not len(v.points):
            continue
        for line_track, path in paths.items():
            for s in np.arange(path.chainage0_m, path.chainage_end_m, 3.0):
                t = car(float(s), tid=1, line_track=line_track)
                fast = v.hidden_by([t], paths, CAR_M, HALF_W, cam)
                v._sector_of = ((float(cam[0]), float(cam[1])), None)  # judged in full, every car
                full = v.hidden_by([t], paths, CAR_M, HALF_W, cam)
                del v._sector_of
                assert fast == full, (spec.zone_id, line_track, s)
                hiding += full is not None
                sector = v._sector(float(cam[0]), float(cam[1]))
                foot = interval_polygon(path, float(s) - CAR_M / 2, float(s) + CAR_M / 2, HALF_W, 2.0)
                skipped += sector is not None and not _may_hide(sector, foot, cam)
    assert hiding > 0 and skipped > 100  # (both kinds met: the test is not vacuous)


def test_a_points_chainage_past_a_tracks_end_runs_on_along_the_ends_heading():
    from estimator.zones import _chainage_on

    from calib.track_geometry import TrackPath
    h = np.radians(30.0)
    p = TrackPath(0.0, 0.0, 0.0, 10.0, ((20.0, 1 / 50.0), (10.0, 0.0)))  # an arc, then a straight to 40 m
    ex, ey, eh = (float(v) for v in p.pose(40.0))
    assert abs(eh - 0.4) < 1e-9  # (20 m of a 50 m radius: 0.4 rad; the straight keeps it)
    # beyond the end, 3 m along its heading and 2 m to its left: 43 m; before the start (heading 0), 5 m back: 5 m
    x, y = ex + 3 * np.cos(eh) - 2 * np.sin(eh), ey + 3 * np.sin(eh) + 2 * np.cos(eh)
    assert _chainage_on(p, x, y) == pytest.approx(43.0, abs=1e-9)
    assert _chainage_on(p, -5.0, 1.0) == pytest.approx(5.0, abs=1e-9)
    # a point whose foot lies inside, just short of an end on an arc: its foot's chainage, not the end's run on
    q = TrackPath(0.0, 0.0, h, 0.0, ((30.0, 1 / 40.0),))
    fx, fy, fh = (float(v) for v in q.pose(29.5))
    x, y = fx - 4.0 * np.sin(fh), fy + 4.0 * np.cos(fh)
    assert _chainage_on(q, x, y) == pytest.approx(float(q.nearest(x, y)[0]), abs=1e-9)
    assert abs(_chainage_on(q, x, y) - 29.5) < 1e-6


def test_only_a_track_started_after_the_loss_and_inside_the_gate_is_the_lost_car_seen_again():
    from estimator.tracking import predicted

    (spec,) = [ZoneSpec(z.zone_id, z.ground_polygon(PATHS)) for z in load_line(LINE).model.zones if z.zone_id == "T2-at-W2"]
    zone = view(spec)

    def held_after(new_tracks, other_at_loss=None):
        d = decider([zone])
        lost = car(100.0, sigma=0.2, tid=5)
        for k in range(3):
            d.decide(k / 25, [lost] + ([other_at_loss] if other_at_loss else []), DARK)
        d.decide(3 / 25, [other_at_loss] if other_at_loss else [], DARK)  # lost here
        z = d.decide(1.0, new_tracks, DARK)[0]
        assert z["state"] != "clear" and z.get("lost_track") == 5  # (seen again or not, it keeps the zone from clear)
        return z["state"] == "occupied"

    # the gate on T2 (both on the lost car's own line track): 4 sigma of the prediction's and the new track's (a
    # 12 m sigma: its footprint beyond the zone may reach it, so the zone is unknown, not occupied by it)
    prediction = predicted(car(100.0, sigma=0.2, tid=5), 1.0 - 2 / 25)
    bound = 4.0 * np.sqrt(prediction.P[0, 0] + 12.0**2)
    assert 100.0 + bound - 12.0 > 122.0
    assert not held_after([car(100.0 + bound - 0.05, sigma=12.0, v=1.0, tid=9)])
    assert held_after([car(100.0 + bound + 0.05, sigma=12.0, v=1.0, tid=9)])
    # an older track first, then one seen again: still seen again (every live track is looked at)
    assert not held_after([car(300.0, sigma=0.5, tid=2), car(100.0 + bound - 0.05, sigma=12.0, v=1.0, tid=9)])
    # a track live at the loss (the newest id then: 7) is not one seen again, even inside the gate
    assert held_after([car(100.0 + bound - 0.05, sigma=12.0, v=1.0, tid=7)], other_at_loss=car(300.0, tid=7))


def test_a_points_distance_to_a_polygon_is_to_its_nearest_edge():
    from estimator.zones import _distance_to_polygon

    def d(x, y, *pts):
        return _distance_to_polygon(np.array(pts, np.float64), x, y)
    assert d(0.0, 0.0, (3.0, 4.0), (3.0, -4.0)) == pytest.approx(3.0)  # a segment: the foot inside
    assert d(0.0, 0.0, (1.0, 0.0), (0.0, 1.0)) == pytest.approx(np.sqrt(0.5))  # a slanted one's middle
    assert d(0.0, 0.0, (1.0, 1.0), (2.0, 3.0)) == pytest.approx(np.sqrt(2.0))  # past its start: the start
    assert d(5.0, 1.0, (1.0, 1.0), (2.0, 2.0)) == pytest.approx(np.hypot(3.0, 1.0))  # past its end: the end
    assert d(-1.0, 2.0, (3.0, 5.0), (3.0, 5.0)) == pytest.approx(5.0)  # a point
    # a square from outside: its nearest edge, or corner; the closing edge (last vertex to first) counts
    square = ((0.0, 0.0), (2.0, 0.0), (2.0, 2.0), (0.0, 2.0))
    assert d(-3.0, 1.0, *square) == pytest.approx(3.0) and d(5.0, 6.0, *square) == pytest.approx(5.0)
    assert d(1.0, -0.5, *square) == pytest.approx(0.5)


def test_a_zones_sector_is_its_points_bearings_and_farthest_distance_from_the_camera():
    from estimator.zones import _may_hide

    v = view(t2_zone(50.0, 80.0))
    cx, cy = SIDES.camera.x_m, SIDES.camera.y_m
    ref, lo, hi, far = v._sector(cx, cy)
    dx, dy = v.points[:, 0] - cx, v.points[:, 1] - cy
    bearings = np.arctan2(dy, dx)
    assert ref == pytest.approx(np.arctan2(dy.mean(), dx.mean()))
    assert (lo, hi) == pytest.approx((float((bearings - ref).min()), float((bearings - ref).max())))
    assert far == pytest.approx(float(np.hypot(dx, dy).max())) and lo < 0 < hi
    # kept for the camera's place; another place, another sector
    assert v._sector(cx, cy) is v._sector(cx, cy) and v._sector(cx + 10.0, cy)[3] == pytest.approx(far - 10.0, abs=0.5)
    # points all round the camera span half a turn or more: no sector
    ring = ZoneView(v.spec, v.intervals, np.array([[10.0, 0.0], [0.0, 10.0], [-10.0, 0.0], [0.0, -10.0]]), None)
    assert ring._sector(0.0, 0.0) is None
    # a car nearer than the zone in its bearings may hide it; one beyond it, or beside its bearings, cannot; one
    # beside the camera (its vertices' bearings a quarter turn apart or more) is judged in full
    sector, cam = v._sector(cx, cy), np.array([cx, cy])

    def foot(path, s):
        return interval_polygon(path, s - CAR_M / 2, s + CAR_M / 2, HALF_W, 2.0)
    t1, t2 = PATHS["T1"], PATHS["T2"]
    assert _may_hide(sector, foot(t2, 40.0), cam)  # on T2 nearer, its near end in the bearings
    assert not _may_hide(sector, foot(t2, 20.0), cam)  # on T2 nearer, all of it seen 4.5 deg or more off
    assert not _may_hide(sector, foot(t2, 130.0), cam)  # beyond the zone's farthest point
    assert not _may_hide(sector, foot(t2, 15.0), cam)  # on T2 near, its inner edge 1 deg right of them
    assert not _may_hide(sector, foot(t1, 200.0), cam)  # on T1 far ahead: beside and beyond
    assert _may_hide(sector, foot(t1, 65.0), cam)  # on T1 ahead: its bearings overlap (judged in full)
    assert _may_hide(sector, foot(t2, 0.0), cam)  # beside the camera: half a turn of bearings


def test_a_moving_camera_trains_zones_are_seen_anew_once_it_has_moved_or_turned_enough():
    from dataclasses import replace as dc_replace

    from calib.track_geometry import CameraOnTrack
    from estimator.zones import MOVE_M, MOVE_RAD

    built = []

    def views_at(sides):
        built.append(sides.camera)
        return [view(t2_zone(), sides=sides)]

    first = view(t2_zone())
    d = ZoneDecider([first], SIDES, CAR_M, HALF_W, ("dark",), views_at=views_at)
    cam = SIDES.camera

    def at(dx=0.0, dy=0.0, dh=0.0):
        return dc_replace(SIDES, camera=CameraOnTrack(cam.x_m + dx, cam.y_m + dy, cam.heading_rad + dh))

    for small in (at(dx=MOVE_M * 0.6), at(dy=-MOVE_M * 0.6), at(dh=MOVE_RAD * 0.9), at(dh=-MOVE_RAD * 0.9)):
        d.move(small)
        assert built == [] and d.views[0] is first and d.sides is small  # the same views, the new place kept
        d.sides = SIDES
    for far in (at(dx=MOVE_M * 1.01), at(dy=-MOVE_M * 1.01), at(dh=MOVE_RAD * 1.01), at(dh=-MOVE_RAD * 1.01)):
        d = ZoneDecider([first], SIDES, CAR_M, HALF_W, ("dark",), views_at=views_at)
        d.move(far)
        assert built[-1] is far.camera and d.views[0] is not first and d.sides is far
    # 0.6 MOVE_M along both axes: 0.85 MOVE_M in all, under the limit (a distance, not each axis)
    d = ZoneDecider([first], SIDES, CAR_M, HALF_W, ("dark",), views_at=views_at)
    n = len(built)
    d.move(at(dx=MOVE_M * 0.6, dy=MOVE_M * 0.6))
    assert len(built) == n
    # built for a standing camera (no views_at): moving it is refused, saying why
    standing = ZoneDecider([first], SIDES, CAR_M, HALF_W, ("dark",))
    with pytest.raises(ValueError, match="this decider was built for a standing camera \\(no views_at\\)"):
        standing.move(at(dx=1.0))
    # a decider that did not know the camera's place takes the first one it is given
    unplaced = ZoneDecider([first], None, CAR_M, HALF_W, ("dark",), views_at=views_at)
    unplaced.move(at(dx=MOVE_M * 0.1))
    assert built[-1] == at(dx=MOVE_M * 0.1).camera and unplaced.sides.camera == built[-1]


def test_passing_over_cars_never_changes_what_hides_a_zone_on_a_tight_curve_either():
    # a 60 m radius curve across the lines of sight to a zone on a straight track (the corners of a car there
    # are not its outline: its outer side bulges 0.7 m past them)
    from calib.track_geometry import CameraOnTrack, TrackPath
    from estimator.plausibility import TrackSides

    straight = TrackPath(-10.0, -4.0, 0.0, 0.0, ((300.0, 0.0),))
    curve = TrackPath(30.0, 15.0, -np.pi / 2, 0.0, ((90.0, 1 / 60.0),))
    sides = TrackSides(CameraOnTrack(0.0, 0.0, 0.0), (("S", straight), ("C", curve)))
    v = view(ZoneSpec("far", interval_polygon(straight, 60.0, 90.0, 1.9)), sides=sides)
    assert len(v.points) and v._sector(0.0, 0.0) is not None
    cam, paths, hiding = np.zeros(2), dict(sides.tracks), 0
    for s in np.arange(0.0, 90.0, 0.5):
        t = car(float(s), tid=1, line_track="C")
        fast = v.hidden_by([t], paths, 26.0, HALF_W, cam)
        v._sector_of = ((0.0, 0.0), None)
        full = v.hidden_by([t], paths, 26.0, HALF_W, cam)
        del v._sector_of
        assert fast == full, s
        hiding += full is not None
    assert 0 < hiding < 180


def test_a_lost_car_is_seen_again_only_on_its_own_or_a_joined_track_at_its_side_and_speed_and_soon():
    from estimator.zones import REACQUIRE_S

    (spec,) = [ZoneSpec(z.zone_id, z.ground_polygon(PATHS)) for z in load_line(LINE).model.zones if z.zone_id == "T2-at-W2"]
    zone = view(spec)

    def state_after(new, after_s=1.0):
        d = decider([zone])
        for k in range(3):
            d.decide(k / 25, [car(100.0, sigma=0.2, tid=5)], DARK)
        d.decide(3 / 25, [], DARK)  # lost here
        z = d.decide(3 / 25 + after_s, [new], DARK)[0]
        return z["state"], z.get("reason") or ""

    seen = car(140.0, sigma=12.0, v=1.0, tid=9)
    st, why = state_after(seen)
    assert st == "unknown" and "may have been seen again as track 9" in why
    # on T1 (no switch joins it to T2): not the lost car, however near
    assert state_after(car(140.0, sigma=12.0, v=1.0, tid=9, line_track="T1"))[0] == "occupied"
    # on T2 but its side on another side line (0.6 m off the lost car's)
    other_side = car(140.0, sigma=12.0, v=1.0, tid=9)
    other_side.lateral_m = 1.55 + 0.6
    assert state_after(other_side)[0] == "occupied"
    # at a speed the lost car could not have reached (the gate on speed: 4 sqrt(0.04 + 0.04 + 1.0^2 x 0.9^2) m/s)
    assert state_after(car(140.0, sigma=12.0, v=4.5, tid=9))[0] == "occupied"
    # seen again too late after the loss
    assert state_after(car(140.0, sigma=12.0, v=1.0, tid=9), after_s=REACQUIRE_S + 0.5)[0] == "occupied"


def test_a_car_lost_moving_along_the_crossover_is_seen_again_past_the_switch_only_at_its_speed_along_the_track_it_joins():
    (spec,) = [ZoneSpec(z.zone_id, z.ground_polygon(PATHS)) for z in load_line(LINE).model.zones if z.zone_id == "T2-at-W2"]
    zone = view(spec)
    x1, t2 = PATHS["X1"], PATHS["T2"]
    # the lost car runs at 2.5 m/s along X1 towards its end at W2 (lost at 50 m, inside the zone: held); a new
    # track on T2 at 150 m with a 12 m sigma (its chainage within the gate; its footprint may reach the zone):
    # the lost car's speed along T2 takes the sign of the two tracks' headings there
    along = float(np.sign(np.cos(float(x1.pose(x1.chainage_end_m)[2]) - float(t2.pose(150.0)[2]))))

    def after(new, at_s=1.0):
        d = decider([zone])
        for k in range(3):
            d.decide(k / 25, [car(50.0 - 2.5 * (2 - k) / 25, sigma=0.2, v=2.5, tid=5, line_track="X1")], DARK)
        d.decide(3 / 25, [], DARK)  # lost here
        return d.decide(at_s, [new], DARK)[0]["state"]

    assert after(car(150.0, sigma=12.0, v=2.5 * along, tid=9)) == "unknown"  # at its speed along T2: seen again
    assert after(car(150.0, sigma=12.0, v=-2.5 * along, tid=9)) == "occupied"  # running the other way: not it
    # the speed gate: 4 sigma of the prediction's speed and the new track's (0.2 m/s) together, either side
    from estimator.tracking import predicted
    p11 = predicted(car(50.0, sigma=0.2, v=2.5, tid=5, line_track="X1"), 1.0 - 2 / 25).P[1, 1]
    bound = 4.0 * np.sqrt(p11 + 0.2**2)
    assert after(car(150.0, sigma=12.0, v=(2.5 + bound - 0.02) * along, tid=9)) == "unknown"
    assert after(car(150.0, sigma=12.0, v=(2.5 + bound + 0.02) * along, tid=9)) == "occupied"
    # within 5 s of the loss (the window written as seconds here, not read from the module): 4.9 s on, standing
    # (its prediction's sigma grown by then), still; 5.1 s on, too late
    def standing(at_s):
        d = decider([zone])
        for k in range(3):
            d.decide(k / 25, [car(100.0, sigma=0.2, tid=5)], DARK)
        d.decide(3 / 25, [], DARK)
        return d.decide(3 / 25 + at_s, [car(160.0, sigma=12.0, v=0.0, tid=9)], DARK)[0]["state"]
    assert standing(4.9) == "unknown" and standing(5.1) == "occupied"


def test_a_lost_car_taken_for_a_track_that_then_runs_away_from_its_prediction_holds_its_zone_occupied_again():
    (spec,) = [ZoneSpec(z.zone_id, z.ground_polygon(PATHS)) for z in load_line(LINE).model.zones if z.zone_id == "T2-at-W2"]
    zone = view(spec)
    d = decider([zone])
    for k in range(3):
        d.decide(k / 25, [car(100.0, sigma=0.2, tid=5)], DARK)
    d.decide(3 / 25, [], DARK)  # lost here, standing
    # a new track 40 m on with a 12 m sigma (within the gate of 4 sigma, its footprint may reach the zone)
    assert d.decide(0.5, [car(140.0, sigma=12.0, tid=9)], DARK)[0]["state"] == "unknown"  # seen again
    z = d.decide(0.54, [car(200.0, sigma=12.0, tid=9)], DARK)[0]  # 100 m off now, past the gate: not the lost car
    assert z["state"] == "occupied" and z["lost_track"] == 5
    # a frame no decision can use keeps the same rule: held occupied while a car lost inside is not seen again
    assert [x["state"] for x in d.unknown("no frame")] == ["occupied"]
    d = decider([zone])
    for k in range(3):
        d.decide(k / 25, [car(100.0, sigma=0.2, tid=5)], DARK)
    d.decide(3 / 25, [], DARK)
    d.decide(0.5, [car(140.0, sigma=12.0, tid=9)], DARK)
    assert [x["state"] for x in d.unknown("no frame")] == ["unknown"]


def test_a_car_seen_again_past_a_switch_where_the_branch_runs_against_the_joined_tracks_chainage():
    # a branch B from (250, 6) ending on M (straight along x) at 150 m, running against M's chainage: a car
    # running along B towards its end runs on along M the other way (its speed along M the negative of B's)
    from calib.track_geometry import CameraOnTrack, TrackPath, join_at
    from estimator.plausibility import TrackSides

    m = TrackPath(0.0, 0.0, 0.0, 0.0, ((300.0, 0.0),))
    b = TrackPath(250.0, 6.0, float(np.arctan2(-6.0, -100.0)), 0.0, ((float(np.hypot(100.0, 6.0)), 0.0),))
    join = join_at("B", b, "end", "M", m, 150.0)
    assert (join.beyond, join.direction) == (1.0, -1.0)
    sides = TrackSides(CameraOnTrack(0.0, 0.0, 0.0), (("M", m), ("B", b)), joins=(join,))
    spec = ZoneSpec("B-end", interval_polygon(b, 60.0, 100.0, 1.9))
    intervals = ZoneView.track_intervals(spec, sides.tracks, HALF_W)
    zone = ZoneView(spec, intervals, np.zeros((0, 2)), "never seen (this test's)")  # a zone it can never clear
    assert "B" in intervals

    def after(v_new):
        d = decider([zone], sides=sides)
        for k in range(3):
            d.decide(k / 25, [car(80.0 - 2.5 * (2 - k) / 25, sigma=0.2, v=2.5, tid=5, line_track="B")], DARK)
        d.decide(3 / 25, [], DARK)  # lost here
        # a new track on M 20 m past the switch (B's 120 m continued, 38 m on), a 12 m sigma: within the gate
        return d.decide(1.0, [car(130.0, sigma=12.0, v=v_new, tid=9, line_track="M")], DARK)[0]["state"]
    assert after(-2.5) == "unknown" and after(2.5) == "occupied"


def test_a_circle_may_hide_a_zone_unless_wholly_beside_its_bearings_or_beyond_its_farthest_point():
    from estimator.zones import _circle_may_hide

    sector, cam = (0.0, -0.1, 0.1, 100.0), np.zeros(2)  # bearings -0.1..0.1 rad about east, out to 100 m

    def at(bearing, d, r=5.0):
        return _circle_may_hide(sector, d * np.cos(bearing), d * np.sin(bearing), r, cam)
    half = np.arcsin(5.0 / 50.0)  # a 5 m circle 50 m off spans this either side of its centre's bearing
    assert at(0.1 + half - 1e-6, 50.0) and not at(0.1 + half + 1e-6, 50.0)  # beside: left of them
    assert at(-0.1 - half + 1e-6, 50.0) and not at(-0.1 - half + 1e-6 - 2e-6, 50.0)  # right of them
    assert at(0.0, 105.0 - 1e-6) and not at(0.0, 105.0 + 1e-6)  # its near edge within the farthest point, or not
    assert at(np.pi, 4.0)  # holding the camera: may
    assert not at(np.pi, 50.0) and not at(-np.pi / 2 + 0.01, 20.0)  # behind, or a quarter turn off
    # the reference bearing counts: the same circle about a sector turned with it
    turned = (2.0, -0.1, 0.1, 100.0)
    assert _circle_may_hide(turned, 50 * np.cos(2.05), 50 * np.sin(2.05), 1.0, cam)
    assert not _circle_may_hide(turned, 50 * np.cos(0.05), 50 * np.sin(0.05), 1.0, cam)
    # and the camera's place: the same circle and sector about a camera elsewhere
    c2 = np.array([3.0, 7.0])
    assert _circle_may_hide(sector, 3.0 + 50.0, 7.0 + 0.0, 5.0, c2)
    assert not _circle_may_hide(sector, 3.0 + 50.0 * np.cos(0.5), 7.0 + 50.0 * np.sin(0.5), 5.0, c2)


def test_a_zone_seen_clear_with_cars_lost_inside_is_held_by_the_newest_not_seen_again_first():
    from estimator.zones import _Lost, _ZoneState

    d = decider([view(t2_zone(40.0, 75.0))])
    clear = {"zone": "Z", "state": "clear", "reason": None}
    st = _ZoneState(state="occupied")
    st.lost = {3: _Lost(car(60.0, tid=3), 1.0, {}, 3), 4: _Lost(car(62.0, tid=4), 2.0, {}, 4, seen_again=8)}
    z = d._held(st, clear, 2.5)
    assert z["state"] == "occupied" and z["lost_track"] == 3  # the older one, not seen again, holds it
    st = _ZoneState(state="occupied")
    st.lost = {4: _Lost(car(62.0, tid=4), 2.0, {}, 4, seen_again=8)}
    z = d._held(st, clear, 2.5)
    assert z["state"] == "unknown" and z["lost_track"] == 4 and "seen again as 8" in z["reason"]
    # held until seen clear for lost_clear_s (2 s): then clear (after the clear run), the lost cars forgotten
    for k in range(1, 60):
        z = d._held(st, clear, 2.5 + k / 25)
    assert z["state"] == "clear" and not st.lost


def test_a_cars_shared_range_error_keeps_a_zone_beside_it_from_clear():
    # a car standing on T2 with its footprint's front end (26 + 12 m) 2 m short of a visible zone at 40-75 m:
    # with the filter's 0.3 m sigma the zone clears (2 m is 6.7 sigma); with 1.5 m of its range's shared error
    # (2 m: 1.3 sigma, a probability of 0.09 >= 0.01) it stays unknown
    zone = view(t2_zone(40.0, 75.0))
    assert zone.static_reason is None

    def states(shared_var):
        d = decider([zone])
        t = car(26.0, sigma=0.3)
        t.shared_var = shared_var
        return [d.decide(k / 25, [t], DARK)[0]["state"] for k in range(4)]
    assert states(0.0)[-1] == "clear"
    assert set(states(1.5**2)) == {"unknown"}


def test_which_car_hides_a_zone_worked_out_by_hand_with_the_camera_off_the_origin():
    # the camera at (0, -8); the zone's side points at x 100-130 m, y -1.5; a middle track M along y = -4 and
    # an outer one O along y = -12 (beyond the camera: no line of sight crosses it). A line of sight to
    # (x, -1.5) crosses M's far body edge (y -2.45) at x 0.854 x and its near edge (y -5.55) at 0.377 x: a
    # 22 m car on M hides the zone when it covers x 85.4-111 at its far edge or 37.7-49 at its near edge
    from calib.track_geometry import TrackPath

    paths = {"M": TrackPath(0.0, -4.0, 0.0, 0.0, ((300.0, 0.0),)), "O": TrackPath(0.0, -12.0, 0.0, 0.0, ((300.0, 0.0),))}
    pts = np.stack([np.arange(100.0, 130.5, 1.0), np.full(31, -1.5)], 1)
    v = ZoneView(ZoneSpec("far", np.array([[100.0, -3.0], [130.0, -3.0], [130.0, 0.0], [100.0, 0.0]])), {}, pts, None)
    cam = np.array([0.0, -8.0])

    def hider(*cars):
        return v.hidden_by(list(cars), paths, 22.0, 1.55, cam)
    # its rear end (120 - 11 = 109 m) just inside 111: hidden; 2.5 m further on it is not
    assert hider(car(120.0, tid=2, line_track="M")) == 2 and hider(car(122.5, tid=2, line_track="M")) is None
    # its front end (28 + 11 = 39 m) just past 37.7: hidden; 2 m back it is not
    assert hider(car(28.0, tid=2, line_track="M")) == 2 and hider(car(26.0, tid=2, line_track="M")) is None
    # cars passed over before it (beyond the zone; beside its bearings on O) leave it found
    assert hider(car(250.0, tid=1, line_track="M"), car(120.0, tid=2, line_track="M")) == 2
    assert hider(car(60.0, tid=1, line_track="O"), car(120.0, tid=2, line_track="M")) == 2
    # one frame's footprints kept by track: another car's never taken for this one's
    cache: dict = {}
    assert v.hidden_by([car(60.0, tid=1, line_track="O")], paths, 22.0, 1.55, cam, cache) is None
    assert v.hidden_by([car(120.0, tid=2, line_track="M")], paths, 22.0, 1.55, cam, cache) == 2
    # a car 3.5 m past hiding it (its rear at 112.5 m), but with a 1 m chainage sigma: 2 sigma further at each
    # end (110.5 m), it may hide it; 1 sigma (111.5 m) not
    doubtful = car(123.5, sigma=1.0, tid=2, line_track="M")
    assert v.hidden_by([doubtful], paths, 22.0, 1.55, cam, spread_sigmas=2.0) == 2
    assert v.hidden_by([doubtful], paths, 22.0, 1.55, cam, spread_sigmas=1.0) is None
    doubtful.shared_var = 2.0**2  # its shared error counts too (the larger of the two: 110.5 m again)
    assert v.hidden_by([doubtful], paths, 22.0, 1.55, cam, spread_sigmas=1.0) == 2


def test_the_decider_spreads_a_hiding_car_by_the_sigmas_that_leave_it_the_clear_probability():
    from scipy.stats import norm

    d = decider([view(t2_zone(40.0, 75.0))])
    assert d._clear_sigmas == pytest.approx(norm.ppf(1 - ZoneSettings().clear_max_probability))
