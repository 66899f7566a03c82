"""Line files (fleet_configs/lines): track geometry, strict loading, cross references, bad input.

Expected positions are derived independently of ``calib.track_geometry``: an arc's points from its
centre and angle, a crossover's lateral shift from its radius and crossing angle.
"""

from __future__ import annotations

import numpy as np
import pytest

from calib.config.files import load_line
from calib.track_geometry import CameraOnTrack, TrackPath, point_in_polygon, polygon_is_simple
from conftest import snapshot

EXAMPLE = "lines/turnout-example.yaml"


def test_an_arc_runs_on_its_circle_and_a_straight_on_its_line():
    r = 190.0
    path = TrackPath(10.0, -2.0, np.radians(30.0), 100.0, ((20.0, 0.0), (50.0, -1.0 / r)))
    x, y, h = path.pose([100.0, 110.0, 120.0])
    assert np.allclose(x, 10.0 + np.array([0, 10, 20]) * np.cos(np.radians(30)))
    assert np.allclose(y, -2.0 + np.array([0, 10, 20]) * np.sin(np.radians(30)))
    # the arc curves right: its centre lies r to the right of the straight's end
    x0, y0 = x[2], y[2]
    cx, cy = x0 + r * np.sin(np.radians(30)), y0 - r * np.cos(np.radians(30))
    s = np.linspace(120.0, 170.0, 6)
    ax, ay, ah = path.pose(s)
    assert np.allclose(np.hypot(ax - cx, ay - cy), r)
    assert np.allclose(ah, np.radians(30.0) - (s - 120.0) / r)
    assert path.chainage_end_m == pytest.approx(170.0)


def test_nearest_finds_the_foot_and_the_signed_offset_of_points_beside_the_track():
    path = TrackPath(0.0, 0.0, 0.0, 0.0, ((30.0, 0.0), (40.0, 1.0 / 150.0), (30.0, 0.0)))
    s = np.linspace(1.0, 99.0, 25)
    x, y, h = path.pose(s)
    for d in (2.5, -1.7):  # left (positive) and right of the direction of travel
        fs, lat, fh = path.nearest(x - d * np.sin(h), y + d * np.cos(h))
        assert np.allclose(fs, s, atol=1e-6) and np.allclose(lat, d) and np.allclose(fh, h)


def test_the_camera_on_a_track_maps_its_level_frame_to_the_ground_and_back():
    path = TrackPath(0.0, 0.0, 0.0, 0.0, ((100.0, 0.0),))
    up = CameraOnTrack.on(path, 10.0)
    assert np.allclose(up.to_ground(4.0, 20.0), (30.0, -4.0))  # 4 m right of x is -4 in y
    down = CameraOnTrack.on(path, 10.0, facing_up=False)
    assert np.allclose(down.to_ground(4.0, 20.0), (-10.0, 4.0))
    off = CameraOnTrack.on(path, 10.0, lateral_offset_right_m=0.5, yaw_right_rad=np.radians(2.0))
    assert (off.x_m, off.y_m) == pytest.approx((10.0, -0.5))
    gx, gy = off.to_ground(0.0, 50.0)  # the axis turned 2 deg to the right
    assert np.degrees(np.arctan2(gy + 0.5, gx - 10.0)) == pytest.approx(-2.0)
    assert np.allclose(off.to_level(*off.to_ground([1.0, -3.0], [5.0, 70.0])), ([1.0, -3.0], [5.0, 70.0]))


def test_simple_polygons_and_points_inside():
    square = [(0, 0), (2, 0), (2, 1), (0, 1)]
    assert polygon_is_simple(square)
    assert not polygon_is_simple([(0, 0), (2, 1), (2, 0), (0, 1)])  # a bow tie
    assert not polygon_is_simple([(0, 0), (1, 0), (2, 0)])  # no area
    assert not polygon_is_simple([(0, 0), (4, 0), (4, 4), (2, 0), (0, 4)])  # a corner touching an edge
    assert list(point_in_polygon([1.0, 3.0, 0.5], [0.5, 0.5, 1.5], square)) == [True, False, False]


def test_the_example_line_is_a_1_in_9_crossover_between_tracks_4_m_apart(fleet_dir):
    line = load_line(fleet_dir / EXAMPLE).model
    x1 = line.track("X1")
    x, y, _ = x1.path().pose([x1.start_chainage_m, x1.end_chainage_m])
    assert y[0] == pytest.approx(0.0) and y[1] == pytest.approx(-4.0, abs=1e-3)
    r, th = 190.0, np.arctan(1 / 9)
    # two switch curves and the straight between: the advance along the tracks
    advance = 2 * r * np.sin(th) + (4.0 - 2 * r * (1 - np.cos(th))) / np.tan(th)
    assert x[1] - x[0] == pytest.approx(advance, abs=1e-3)
    w2 = {t.turnout_id: t for t in line.turnouts}["W2"]
    assert w2.chainage_m == pytest.approx(x[1], abs=1e-3)


@pytest.mark.parametrize("old, new, field, message", [
    ('track: "T2"\n    from_chainage_m', 'track: "T9"\n    from_chainage_m', "zones[1].track", "no track 'T9'"),
    ('branch: "X1"\n    branch_end: "end"', 'branch: "X2"\n    branch_end: "end"', "turnouts[1].branch", "no track 'X2'"),
    ("chainage_m: 117.0464", "chainage_m: 116.5", "turnouts[1].chainage_m", "do not meet"),
    ("radius_m: 190.0", "radius_m: 150.0", "turnouts[1].chainage_m", "do not meet"),
    ('branch_end: "start"\n    ratio_n: 9.0', 'branch_end: "start"\n    ratio_n: 12.0', "turnouts[0].ratio_n", "1:12"),
    ("to_chainage_m: 122.0464", "to_chainage_m: 422.0", "zones[1].to_chainage_m", "lies off track 'T2'"),
    ('zone_id: "T2-at-W2"', 'zone_id: "crossover"', "zones[1].zone_id", "used twice"),
    ("      - x_m: 32.5\n        y_m: -1.85\n      - x_m: 32.5\n        y_m: -2.15",
     "      - x_m: 32.5\n        y_m: -2.15\n      - x_m: 32.5\n        y_m: -1.85", "occluders[0].footprint", "simple polygon"),
])
def test_a_broken_line_fails_validation_naming_file_and_field_and_changes_nothing(fleet, old, new, field, message):
    path = fleet.root / EXAMPLE
    text = path.read_text()
    assert text.count(old) == 1, old
    path.write_text(text.replace(old, new))
    before = snapshot(fleet.root)
    out = fleet.json("validate", code=1)
    errors = [e for e in out["errors"] if e["file"].endswith("turnout-example.yaml")]
    assert errors and errors[0]["field"] == field and message in errors[0]["message"], out["errors"]
    assert errors[0]["line"] is not None
    assert snapshot(fleet.root) == before


def test_a_zone_is_a_track_interval_or_a_polygon_not_both(fleet):
    path = fleet.root / EXAMPLE
    text = path.read_text()
    path.write_text(text.replace("    half_width_m: 1.9\n    polygon: []\n  - zone_id: \"T2-at-W2\"",
                                 "    half_width_m: 1.9\n    polygon: [{x_m: 0, y_m: 0}, {x_m: 1, y_m: 0}, {x_m: 1, y_m: 1}]\n"
                                 "  - zone_id: \"T2-at-W2\""))
    out = fleet.json("validate", code=1)
    assert out["errors"][0]["field"] == "zones[0].track" and "either" in out["errors"][0]["message"]


def test_the_line_schema_is_exported_and_documented(fleet):
    schema = fleet.json("schema", "line")
    assert {"tracks", "turnouts", "zones", "occluders", "ground_frame"} <= set(schema["properties"])
    r = fleet("schema", "line", "--markdown")
    assert r.exit_code == 0 and "radius_m" in r.stdout and "ratio_n" in r.stdout


def _line(branch_pieces, ratio_n=9.0):
    from calib.config.schema import GroundPoint, Line, Track, TrackPiece, Turnout

    return Line(line_id="l", name="n", ground_frame="g",
                tracks=(Track(track_id="A", start=GroundPoint(x_m=0.0, y_m=0.0), start_heading_deg=0.0,
                              pieces=(TrackPiece(length_m=300.0),)),
                        Track(track_id="B", start=GroundPoint(x_m=50.0, y_m=0.0), start_heading_deg=0.0,
                              pieces=tuple(TrackPiece(length_m=a, radius_m=b) for a, b in branch_pieces))),
                turnouts=(Turnout(turnout_id="W", track="A", chainage_m=50.0, branch="B", ratio_n=ratio_n),))


def test_a_turnouts_1_in_n_is_read_at_its_crossing_whatever_the_branch_does_beyond():
    from calib.config.fields import ModelInvalid

    r, th = 190.0, np.arctan(1 / 9)
    switch = (r * th, -r)
    # the branch leaves A by a gauge on its straight (the switch curve alone shifts it 1.16 m), then curves on
    _line([switch, (10.0, None), (60.0, -300.0)])
    with pytest.raises(ModelInvalid, match="1:12 crosses at 4.76 deg, but the branch meets track 'A' at 6.34 deg"):
        _line([switch, (10.0, None), (60.0, -300.0)], ratio_n=12.0)
    with pytest.raises(ModelInvalid, match="never leaves track 'A' by a gauge"):
        _line([(5.0, -r), (5.0, r)])


def test_a_track_path_needs_pieces_of_positive_length_and_runs_on_past_its_ends():
    with pytest.raises(ValueError, match="at least one piece"):
        TrackPath(0.0, 0.0, 0.0, 0.0, ())
    with pytest.raises(ValueError, match="positive length"):
        TrackPath(0.0, 0.0, 0.0, 0.0, ((10.0, 0.0), (0.0, 0.0)))
    path = TrackPath(1.0, 2.0, 0.0, 5.0, ((10.0, 0.0), (20.0, 1.0 / 100.0)))
    assert path.length_m == pytest.approx(30.0) and path.chainage_end_m == pytest.approx(35.0)
    # before its start the first piece runs on backwards; past its end the last (the arc) runs on
    x, y, h = path.pose([0.0, 15.0, 45.0])
    assert (x[0], y[0], h[0]) == pytest.approx((-4.0, 2.0, 0.0))
    assert (x[1], y[1], h[1]) == pytest.approx((11.0, 2.0, 0.0))
    assert h[2] == pytest.approx(30.0 / 100.0)
    assert np.hypot(x[2] - 11.0, y[2] - 102.0) == pytest.approx(100.0)  # on the arc's circle, centre 100 m left
    # a point beyond the ends has its foot at the nearer end (clamped)
    s, lat, _ = path.nearest([-3.0, 200.0], [2.5, 2.0])
    assert s[0] == pytest.approx(5.0) and lat[0] == pytest.approx(0.5)
    assert s[1] == pytest.approx(35.0) or s[1] == pytest.approx(5.0)


def test_nearest_on_an_arc_curving_right_and_a_point_past_its_end():
    r = 80.0
    path = TrackPath(0.0, 0.0, np.radians(90.0), 0.0, ((np.pi * r / 2, -1.0 / r),))  # a quarter circle to the right
    # its centre at (80, 0); the arc from (0, 0) heading north to (80, 80) heading east
    s, lat, h = path.nearest([-2.0, 80.0, 40.0, 120.0], [0.0, 83.0, 40.0, 40.0])
    assert s[0] == pytest.approx(0.0, abs=1e-9) and lat[0] == pytest.approx(2.0)  # 2 m to the left of its start
    assert s[1] == pytest.approx(np.pi * r / 2) and lat[1] == pytest.approx(3.0)  # 3 m left of its end (north of it)
    assert h[1] == pytest.approx(0.0)
    # (40, 40): 56.6 m from the centre at 135 deg, halfway along the arc and 23.4 m inside it (to the right)
    assert s[2] == pytest.approx(np.pi * r / 4) and lat[2] == pytest.approx(np.hypot(40, 40) - r)
    # (120, 40): at 45 deg from the centre, past the arc's end (90 deg): its foot is the end
    assert s[3] == pytest.approx(np.pi * r / 2)


def test_point_in_polygon_and_simple_polygons_edge_cases():
    tri = [(0.0, 0.0), (4.0, 0.0), (0.0, 3.0)]
    assert polygon_is_simple(tri) and not polygon_is_simple(tri[:2])
    assert list(point_in_polygon([1.0, 3.0, -0.1, 1.0], [1.0, 2.0, 1.0, -0.1], tri)) == [True, False, False, False]
    # collinear overlapping edges (a polygon doubling back on itself) and a repeated corner are not simple
    assert not polygon_is_simple([(0, 0), (2, 0), (1, 0), (1, 1)])
    assert not polygon_is_simple([(0, 0), (2, 0), (2, 2), (2, 0), (0, 2)])


def test_segments_cross_a_polygon_as_the_orientation_test_says_and_at_its_boundaries():
    from calib.track_geometry import _segments_cross, segments_cross

    rng = np.random.default_rng(4)
    p0 = np.array([3.0, -7.0])  # away from the origin, so that no sign slip hides
    poly = np.array([[10.0, -2.0], [16.0, -5.0], [14.0, 3.0], [9.0, 4.0]])  # convex, oblique edges
    ends = rng.uniform([-5.0, -15.0], [30.0, 15.0], (400, 2))
    want = [any(_segments_cross(p0, e, a, b) for a, b in zip(poly, np.roll(poly, -1, axis=0))) for e in ends]
    got = segments_cross(p0, ends, poly)
    assert got.tolist() == want and 50 < sum(want) < 350
    # touching counts: an end exactly on an edge (t = 1), through a corner (u = 0 or 1), starting on an edge (t = 0)
    square = np.array([[0.0, 0.0], [4.0, 0.0], [4.0, 4.0], [0.0, 4.0]])
    assert segments_cross([2.0, -3.0], np.array([[2.0, 0.0]]), square).tolist() == [True]
    assert segments_cross([-2.0, -2.0], np.array([[6.0, 6.0]]), square).tolist() == [True]
    assert segments_cross([-2.0, 2.0], np.array([[0.0, 4.0]]), square).tolist() == [True]
    assert segments_cross([2.0, 0.0], np.array([[2.0, -5.0]]), square).tolist() == [True]
    assert segments_cross([5.0, -1.0], np.array([[5.0, -3.0], [4.5, 5.0]]), square).tolist() == [False, False]
    # a segment along an edge's line (parallel) does not count by that edge
    assert segments_cross([-3.0, 0.0], np.array([[-1.0, 0.0]]), square).tolist() == [False]
    # integer inputs are taken as floats
    assert segments_cross(np.array([2, -3]), np.array([[2, 1]]), square.astype(int)).tolist() == [True]


def test_a_band_polygon_follows_the_centre_line_either_side_on_a_curve():
    from calib.track_geometry import TrackPath, band_polygon

    path = TrackPath(10.0, -3.0, 0.4, 0.0, ((30.0, 1 / 50.0),))  # a curve, heading 0.4 rad at its start
    poly = band_polygon(path, 2.0, 9.5, 1.5, step_m=2.0)
    s = np.linspace(2.0, 9.5, 5)  # ceil(7.5 / 2) + 1 samples, the ends included
    x, y, h = path.pose(s)
    left = np.stack([x - 1.5 * np.sin(h), y + 1.5 * np.cos(h)], 1)
    right = np.stack([x + 1.5 * np.sin(h), y - 1.5 * np.cos(h)], 1)
    assert poly.shape == (10, 2)
    assert np.allclose(poly[:5], left, atol=1e-12) and np.allclose(poly[5:], right[::-1], atol=1e-12)
    assert band_polygon(path, 2.0, 2.1, 1.0).shape == (4, 2)  # a short interval: its two ends


def test_a_body_overlaps_a_polygon_by_its_centre_line_as_well_as_its_sides():
    from calib.track_geometry import TrackPath, body_in_polygon

    path = TrackPath(0.0, 0.0, 0.0, 0.0, ((100.0, 0.0),))
    strip = np.array([[10.0, -0.2], [20.0, -0.2], [20.0, 0.2], [10.0, 0.2]])  # narrower than the body
    assert body_in_polygon(path, np.array([15.0, 25.0]), 1.5, strip).tolist() == [True, False]


def test_a_one_piece_straight_tracks_nearest_points_are_the_general_paths():
    from calib.track_geometry import TrackPath

    # the same straight line as one piece (projected) and as two (searched piece by piece), headed 0.6 rad
    one = TrackPath(3.0, -2.0, 0.6, 10.0, ((50.0, 0.0),))
    two = TrackPath(3.0, -2.0, 0.6, 10.0, ((20.0, 0.0), (30.0, 0.0)))
    rng = np.random.default_rng(2)
    x, y = rng.uniform(-40.0, 80.0, 200), rng.uniform(-40.0, 80.0, 200)  # before its start and past its end too
    got, want = one.nearest(x, y), two.nearest(x, y)
    for g, w in zip(got, want):
        assert np.allclose(g, w, atol=1e-9)
    s, lat, h = got
    assert s.min() == 10.0 and s.max() == 60.0 and np.all(h == 0.6)
    # a point 2 m left of the line 5 m on
    s, lat, _ = one.nearest(3.0 + 5 * np.cos(0.6) - 2 * np.sin(0.6), -2.0 + 5 * np.sin(0.6) + 2 * np.cos(0.6))
    assert float(s) == pytest.approx(15.0) and float(lat) == pytest.approx(2.0)


def test_closed_segments_share_a_point_exactly_when_an_exact_parametric_solve_says_so():
    from fractions import Fraction

    from calib.track_geometry import _segments_cross

    def cross(a, b):
        return a[0] * b[1] - a[1] * b[0]

    def oracle(p1, p2, q1, q2):
        p1, p2, q1, q2 = ([Fraction(v) for v in pt] for pt in (p1, p2, q1, q2))
        d, e, w = (p2[0] - p1[0], p2[1] - p1[1]), (q2[0] - q1[0], q2[1] - q1[1]), (q1[0] - p1[0], q1[1] - p1[1])
        den = cross(d, e)
        if den != 0:
            t, u = cross(w, e) / den, cross(w, d) / den
            return 0 <= t <= 1 and 0 <= u <= 1
        if cross(w, d) != 0 or cross(w, e) != 0:
            return False  # parallel, apart (or a point off the other's line)
        for k in (0, 1):  # collinear (or points): their extents overlap on both axes
            if max(min(p1[k], p2[k]), min(q1[k], q2[k])) > min(max(p1[k], p2[k]), max(q1[k], q2[k])):
                return False
        return True
    rng = np.random.default_rng(7)
    pts = rng.integers(0, 5, size=(3000, 4, 2)).astype(float)  # a small grid: many touching and collinear cases
    got = [_segments_cross(*c) for c in pts]
    want = [oracle(*c) for c in pts]
    assert got == want
    assert 0.2 < np.mean(want) < 0.8


def test_the_pieces_between_two_chainages_retrace_the_track_either_way():
    # a straight, a left arc and a straight: the pieces met from 12 m to 27 m (3 m, the arc's 10 m, 2 m), and back
    p = TrackPath(1.0, 2.0, 0.3, 10.0, ((5.0, 0.0), (10.0, 0.1), (5.0, 0.0)))
    assert p.pieces_between(12.0, 27.0) == [pytest.approx((3.0, 0.0)), pytest.approx((10.0, 0.1)), pytest.approx((2.0, 0.0))]
    assert p.pieces_between(27.0, 12.0) == [pytest.approx((2.0, 0.0)), pytest.approx((10.0, -0.1)), pytest.approx((3.0, 0.0))]
    assert p.pieces_between(16.0, 18.5) == [pytest.approx((2.5, 0.1))] and p.pieces_between(13.0, 13.0) == []
    # run from either end, the pieces land where the track's own pose says, heading along or against it
    for a, b in ((12.0, 27.0), (27.0, 12.0), (10.0, 30.0), (14.0, 15.5)):
        x, y, h = (float(v) for v in p.pose(a))
        back = a > b
        r = TrackPath(x, y, h + (np.pi if back else 0.0), 0.0, tuple(p.pieces_between(a, b)))
        xe, ye, he = (float(v) for v in r.pose(r.length_m))
        x1, y1, h1 = (float(v) for v in p.pose(b))
        assert (xe, ye) == pytest.approx((x1, y1), abs=1e-9) and np.cos(he - h1) == pytest.approx(-1.0 if back else 1.0)
        assert r.length_m == pytest.approx(abs(b - a))


def test_a_join_continues_a_branch_off_its_end_along_the_track_it_meets_either_way():
    from calib.track_geometry import join_at

    main = TrackPath(0.0, 0.0, 0.0, 100.0, ((200.0, 0.0),))  # +x from chainage 100
    # a branch whose start meets the main track at chainage 150 (x = 50), running off to +x, +y at 6 deg
    h = np.radians(6.0)
    leaving = TrackPath(50.0, 0.0, h, 0.0, ((30.0, 0.0),))
    j = join_at("B", leaving, "start", "M", main, 150.0)
    # off its start (decreasing chainage) a car heads back towards -x: decreasing main chainage
    assert (j.track_id, j.end_chainage_m, j.beyond, j.onto, j.onto_chainage_m, j.direction) == ("B", 0.0, -1.0, "M", 150.0, -1.0)
    assert j.carry(-2.0, -3.0) == pytest.approx((148.0, -3.0)) and j.carry(0.0, -3.0) is None and j.carry(1.0, 3.0) is None
    # a branch whose end meets the main track, arriving heading -x (a track laid the other way): off its end a car
    # runs on towards decreasing main chainage
    arriving = TrackPath(80.0, 10.0, np.pi + h, 5.0, ((10.0 / np.sin(h), 0.0),))
    x, y, _ = arriving.pose(arriving.chainage_end_m)
    assert (float(x), float(y)) == pytest.approx((80.0 - 10.0 / np.tan(h), 0.0), abs=1e-9)
    k = join_at("A", arriving, "end", "M", main, 100.0 + 80.0 - 10.0 / np.tan(h))
    assert (k.end_chainage_m, k.beyond, k.direction) == (pytest.approx(arriving.chainage_end_m), 1.0, -1.0)
    s2, v2 = k.carry(arriving.chainage_end_m + 4.0, 2.0)
    assert s2 == pytest.approx(k.onto_chainage_m - 4.0) and v2 == pytest.approx(-2.0)
    assert k.carry(arriving.chainage_end_m - 0.5, 2.0) is None


def test_a_join_at_a_steep_angle_onto_a_track_not_laid_along_x_keeps_the_way_the_branch_points():
    import math

    from calib.track_geometry import TrackPath, join_at

    # M runs at 1 rad from the ground x axis; B meets it at its 100 m, arriving 80 deg to its left (still
    # ahead along M: cos 80 deg > 0), and left from its start it points the other way
    m = TrackPath(0.0, 0.0, 1.0, 0.0, ((200.0, 0.0),))
    h = 1.0 + math.radians(80.0)
    ex, ey = 100.0 * math.cos(1.0), 100.0 * math.sin(1.0)
    b = TrackPath(ex - 50.0 * math.cos(h), ey - 50.0 * math.sin(h), h, 0.0, ((50.0, 0.0),))
    j = join_at("B", b, "end", "M", m, 100.0)
    assert (j.beyond, j.direction, j.end_chainage_m) == (1.0, 1.0, 50.0)
    # the same branch laid the other way (its start on M): past its start it runs against M's chainage
    back = TrackPath(ex, ey, h + math.pi, 0.0, ((50.0, 0.0),))
    j = join_at("B", back, "start", "M", m, 100.0)
    assert (j.beyond, j.direction, j.end_chainage_m) == (-1.0, 1.0, 0.0)
