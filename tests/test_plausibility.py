"""Plausibility of a ranged band (estimator.plausibility): heights above the rail, lateral offset, windows, range.

The detections here are built from world points projected into the camera
(``project_level_points``), not from the checks' own inverse: a band on a
vertical side at known heights and lateral offset, its samples' ranges the
true horizontal ranges.
"""

from __future__ import annotations

import numpy as np
import pytest

from calib.level import project_level_points
from estimator.bandgeometry import Calibration
from estimator.plausibility import (
    HEIGHT_SIGMAS,
    LAYOUT_SIGMAS,
    MAX_RANGE_M,
    RESOLVED_PX,
    Limits,
    rejection,
    windows_seen,
)
from estimator.stock import StockCandidate
from sim.rig import default_rig

RIG = default_rig(8.0)
CAL = Calibration(RIG.camera, RIG.pitch_rad, RIG.roll_rad)
CAM_H = RIG.height_above_rail_m
STOCK = StockCandidate("s", 0.793, 9, window_width_m=1.2, window_pitch_m=2.1, window_corner_radius_m=0.12,
                       window_bottom_above_rail_m=1.85)
LIMITS = Limits(CAM_H, 0.05, 8.0)


def band(x_m=4.0, z0=25.0, z1=40.0, bottom_m=1.85, height_m=0.793, rel_sigma=0.01, n=40, windows=None):
    """A detection of a band on the vertical plane X = ``x_m``, edges at ``bottom_m`` and ``bottom_m + height_m``."""
    z = np.linspace(z0, z1, n)
    pts = lambda h: np.stack([np.full(n, x_m), np.full(n, CAM_H - h), z], -1)  # level frame: Y down from the camera
    q_b = project_level_points(CAL.camera, pts(bottom_m), CAL.pitch_rad, CAL.roll_rad)
    q_t = project_level_points(CAL.camera, pts(bottom_m + height_m), CAL.pitch_rad, CAL.roll_rad)
    r = np.hypot(x_m, z)
    samples = [{"u": float(a[0]), "v_top": float(b[1]), "v_bottom": float(a[1]), "range_m": float(rr),
                "range_sigma_m": float(rr * rel_sigma), "x_m": x_m, "z_m": float(zz)}
               for a, b, rr, zz in zip(q_b, q_t, r, z)]
    # the columns of the bottom and top points differ a little (the verticals lean): the check reads each edge's row
    return {"range_m": float(np.median(r)), "range_sigma_m": float(np.median(r) * rel_sigma), "stock": "s",
            "window_height_m": height_m, "samples": samples, "windows": windows or {}}


def test_a_band_at_the_stocks_window_heights_where_a_track_can_be_passes():
    assert rejection(band(), STOCK, CAL, LIMITS) is None
    assert rejection(band(x_m=-4.0), STOCK, CAL, LIMITS) is None


def test_a_ceiling_strip_or_a_platform_edge_is_rejected_by_its_height_above_the_rail():
    high = rejection(band(bottom_m=4.2), STOCK, CAL, LIMITS)
    assert high[0] == "height" and "above the stock's 1.85 m" in high[1]
    low = rejection(band(bottom_m=0.9), STOCK, CAL, LIMITS)
    assert low[0] == "height" and "below the stock's" in low[1]


def test_the_height_tolerance_is_the_stocks_plus_sigmas_of_the_camera_height_range_and_pitch():
    # a band raised by dh, ranged right: both edges lie dh high. With a relative range sigma rel and no other,
    # an edge e lying b_e below the camera when in place is allowed tol_e + K rel (b_e - dh): the band is
    # rejected from dh* = (tol_e + K rel b_e) / (1 + K rel), the least over both edges (the upper: nearer the
    # camera's height, a range error moves it less)
    rel, k = 0.05, HEIGHT_SIGMAS
    edges = ((STOCK.window_bottom_above_rail_tol_m, CAM_H - 1.85),
             (STOCK.window_bottom_above_rail_tol_m + STOCK.window_height_tol_m, CAM_H - 1.85 - 0.793))
    dh_star = min((tol + k * rel * b) / (1 + k * rel) for tol, b in edges)
    still = Limits(CAM_H, 0.0, 8.0, 0.0)
    inside = band(z0=30.0, z1=30.0, bottom_m=1.85 + 0.97 * dh_star, n=3, rel_sigma=rel)
    outside = band(z0=30.0, z1=30.0, bottom_m=1.85 + 1.03 * dh_star, n=3, rel_sigma=rel)
    assert rejection(inside, STOCK, CAL, still) is None
    assert rejection(outside, STOCK, CAL, still)[0] == "height"
    assert "upper edge" in rejection(outside, STOCK, CAL, still)[1]
    # lowered, an edge lies farther below the camera: it is allowed tol_e + K rel (b_e + dh)
    dh_low = min((tol + k * rel * b) / (1 - k * rel) for tol, b in edges)
    assert rejection(band(z0=30.0, z1=30.0, bottom_m=1.85 - 0.97 * dh_low, n=3, rel_sigma=rel), STOCK, CAL, still) is None
    assert rejection(band(z0=30.0, z1=30.0, bottom_m=1.85 - 1.03 * dh_low, n=3, rel_sigma=rel), STOCK, CAL, still)[0] == "height"
    # a camera that bounces allows its height's sigma; a pitch sigma (measured, or the body's in service)
    # allows the range times it
    assert rejection(outside, STOCK, CAL, Limits(CAM_H, 0.08, 8.0, 0.0)) is None
    pitchy = Calibration(CAL.camera, CAL.pitch_rad, CAL.roll_rad, pitch_std_rad=0.002)
    assert rejection(outside, STOCK, pitchy, still) is None
    assert rejection(outside, STOCK, CAL, Limits(CAM_H, 0.0, 8.0, 0.002)) is None
    assert rejection(band(bottom_m=1.85 + 1.0), STOCK, pitchy, still)[0] == "height"


def test_a_far_band_raised_as_the_bodys_pitch_in_service_raises_it_is_not_rejected():
    # 0.2 deg at 100 m raises the band 0.35 m: within 4 sigmas of a 0.1 deg in-service pitch there
    dh = 100.0 * np.tan(np.radians(0.2))
    far = band(z0=95.0, z1=105.0, bottom_m=1.85 + dh)
    assert rejection(far, STOCK, CAL, LIMITS) is None
    assert rejection(far, STOCK, CAL, Limits(CAM_H, 0.05, 8.0, 0.0))[0] == "height"


def test_without_the_heights_the_height_check_does_not_run_and_says_why():
    high = band(bottom_m=4.2)
    assert rejection(high, STOCK, CAL, Limits(None)) is None
    assert Limits(None).height_check_missing([STOCK]) == "mounting.height_above_rail_m is not set"
    no_bottom = StockCandidate("t", 0.793, 9)
    assert rejection(high, no_bottom, CAL, LIMITS) is None
    assert LIMITS.height_check_missing([STOCK, no_bottom]) == "window_bottom_above_rail_m is not set for t"
    assert LIMITS.height_check_missing([STOCK]) is None


def test_a_side_beyond_where_a_track_can_be_is_rejected():
    # at 25-40 m (median 32.5 m) a track diverging at up to 8 deg lies within 8 + 32.5 tan(8 deg) = 12.6 m
    allowed = 8.0 + 32.5 * np.tan(np.radians(8.0))
    far = rejection(band(x_m=allowed + 0.2), STOCK, CAL, LIMITS)
    assert far[0] == "lateral" and f"{allowed + 0.2:.1f} m to the right at 32 m" in far[1]
    assert rejection(band(x_m=allowed - 0.2), STOCK, CAL, LIMITS) is None
    assert rejection(band(x_m=-allowed - 0.2), STOCK, CAL, LIMITS)[1].count("to the left") == 1
    assert rejection(band(x_m=9.0), STOCK, CAL, Limits(CAM_H, 0.05, 8.0, max_track_heading_rad=0.0))[0] == "lateral"
    assert rejection(band(x_m=9.0), STOCK, CAL, Limits(CAM_H, 0.05, 10.0, max_track_heading_rad=0.0)) is None


def _m_per_px(det) -> float:
    p = np.array([[s["x_m"], s["z_m"]] for s in det["samples"]])
    u = np.array([s["u"] for s in det["samples"]])
    return float(np.max(np.linalg.norm(np.diff(p, axis=0), axis=1) / np.abs(np.diff(u))))


def test_resolved_windows_must_have_the_stocks_width_and_pitch_and_one_car_no_more_windows_than_it_has():
    near = band(z0=12.0, z1=20.0)
    m_px = _m_per_px(near)
    assert RESOLVED_PX * m_px < 0.9  # resolved: a window and a gap span enough columns
    sigma = np.hypot(np.sqrt(2) * m_px, 0.01 * 1.2)
    allowed_w = STOCK.window_width_tol_m + LAYOUT_SIGMAS * sigma
    ok = dict(near, windows=windows_seen(6, 1.2 + 0.95 * allowed_w, 2.1, None))
    assert rejection(ok, STOCK, CAL, LIMITS) is None
    wide = rejection(dict(near, windows=windows_seen(6, 1.2 + 1.05 * allowed_w, 2.1, None)), STOCK, CAL, LIMITS)
    assert wide[0] == "windows" and "window width" in wide[1]
    allowed_p = STOCK.window_pitch_tol_m + LAYOUT_SIGMAS * np.hypot(np.sqrt(2) * m_px, 0.01 * 2.1)
    assert rejection(dict(near, windows=windows_seen(6, 1.2, 2.1 - 0.95 * allowed_p, None)), STOCK, CAL, LIMITS) is None
    assert "window pitch" in rejection(dict(near, windows=windows_seen(6, 1.2, 2.1 - 1.05 * allowed_p, None)),
                                       STOCK, CAL, LIMITS)[1]
    # a spacing over too few runs is not judged; a width is, on any run (a lit strip without gaps is one run)
    assert rejection(dict(near, windows=windows_seen(3, 1.2, 3.0, None)), STOCK, CAL, LIMITS) is None
    assert "window width 6.00 m" in rejection(dict(near, windows=windows_seen(1, 6.0, None, None)), STOCK, CAL, LIMITS)[1]
    # more windows than a car has, resolved or not
    eleven = rejection(dict(near, windows=windows_seen(11, None, None, 11)), STOCK, CAL, LIMITS)
    assert eleven == ("windows", "11 windows in one car; the stock has 9")
    assert rejection(dict(near, windows=windows_seen(10, None, None, 10)), STOCK, CAL, LIMITS) is None  # one split


def test_windows_not_resolved_at_the_bands_far_end_are_not_judged():
    far = band(z0=60.0, z1=110.0)
    assert RESOLVED_PX * _m_per_px(far) > 0.9
    assert rejection(dict(far, windows=windows_seen(8, 3.0, 6.0, None)), STOCK, CAL, LIMITS) is None


def test_an_implausible_range_or_sigma_is_rejected_first():
    d = band()
    assert rejection(dict(d, range_m=MAX_RANGE_M + 1), STOCK, CAL, LIMITS)[0] == "range"
    assert rejection(dict(d, range_sigma_m=0.21 * d["range_m"]), STOCK, CAL, LIMITS)[0] == "range"
    assert rejection(dict(d, range_sigma_m=0.19 * d["range_m"]), STOCK, CAL, LIMITS) is None


def test_lengths_along_a_side_seen_at_a_grazing_angle_are_allowed_its_headings_error_but_not_their_ratio():
    near = band(z0=12.0, z1=20.0)
    grazing = dict(near, side_line={"x_m": 4.0, "z_m": 0.0, "heading_deg": 0.0})  # the side along Z: rays meet it at 12-18 deg
    # both lengths 15 % long (a heading error scales every length along the band): plausible on a side seen so,
    # not where nothing makes lengths uncertain but the range's 1 %
    scaled = windows_seen(6, 1.2 * 1.15, 2.1 * 1.15, None)
    assert rejection(dict(grazing, windows=scaled), STOCK, CAL, LIMITS) is None
    assert rejection(dict(near, windows=scaled), STOCK, CAL, LIMITS)[0] == "windows"
    # a width 30 % wide at the stock's spacing: the ratio, which the heading does not scale, is off
    wide = rejection(dict(grazing, windows=windows_seen(6, 1.2 * 1.3, 2.1, None)), STOCK, CAL, LIMITS)
    assert wide[0] == "windows" and "of their spacing wide, the stock's 0.57" in wide[1]
    assert rejection(dict(grazing, windows=windows_seen(6, 1.2 * 1.05, 2.1, None)), STOCK, CAL, LIMITS) is None


def test_a_detection_scaled_to_another_stock_scales_every_range_and_length():
    from estimator.plausibility import scaled_detection

    d = dict(band(), windows=windows_seen(6, 1.2, 2.1, 9), side_line={"x_m": 4.0, "z_m": 0.0, "heading_deg": 0.0})
    s = scaled_detection(d, 1.25)
    assert s["range_m"] == 1.25 * d["range_m"] and s["range_sigma_m"] == 1.25 * d["range_sigma_m"]
    for a, b in zip(d["samples"], s["samples"]):
        assert [b[k] for k in ("range_m", "range_sigma_m", "x_m", "z_m")] == [1.25 * a[k] for k in ("range_m", "range_sigma_m", "x_m", "z_m")]
        assert (b["u"], b["v_top"], b["v_bottom"]) == (a["u"], a["v_top"], a["v_bottom"])
    assert s["windows"] == {"runs": 6, "width_m": 1.5, "pitch_m": 2.1 * 1.25, "count": 9}
    assert s["side_line"]["x_m"] == 5.0 and d["samples"][0]["range_m"] != s["samples"][0]["range_m"]


# ------------------------------------------------------------------ the lateral check with a line


def _line_limits(at="T1:0", **mounting):
    from dataclasses import replace

    from calib.config.schema import Mounting
    from estimator.train_setup import track_sides_of

    sides, _ = track_sides_of(SHIPPED_LINE, at, Mounting(**mounting))
    return replace(LIMITS, line=sides)


SHIPPED_LINE = __import__("pathlib").Path(__file__).parents[1] / "fleet_configs/lines/turnout-example.yaml"
WIDE = StockCandidate("s", 0.793, 9, window_width_m=1.2, window_pitch_m=2.1, window_corner_radius_m=0.12,
                      window_bottom_above_rail_m=1.85, body_width_m=3.1)


def test_with_the_line_a_side_must_lie_beside_one_of_its_tracks():
    # the example line: T2 4 m right of T1 (the camera's). A 3.1 m body on T2 shows its side 2.45 m right
    on_line = _line_limits()
    assert rejection(band(x_m=2.45), WIDE, CAL, on_line) is None
    for x in (5.5, -2.45, 4.0):  # a wall's panel, nothing on our left, T2's centre line
        assert rejection(band(x_m=x), WIDE, CAL, LIMITS) is None  # the limit without a line lets them all pass
        why = rejection(band(x_m=x), WIDE, CAL, on_line)
        assert why[0] == "lateral" and "track" in why[1], (x, why)
    # facing down the line, T2 lies on the left; a camera mounted 0.5 m right sees T2's side 0.5 m nearer
    assert rejection(band(x_m=-2.45), WIDE, CAL, _line_limits("T1:200:down")) is None
    assert rejection(band(x_m=2.45), WIDE, CAL, _line_limits("T1:200:down"))[0] == "lateral"
    assert rejection(band(x_m=1.95), WIDE, CAL, _line_limits(lateral_offset_m=0.5)) is None
    assert rejection(band(x_m=2.45), WIDE, CAL, _line_limits(lateral_offset_m=0.5, lateral_offset_std_m=0.0)) is None
    assert rejection(band(x_m=2.95), WIDE, CAL, _line_limits(lateral_offset_m=0.5))[0] == "lateral"


def test_the_line_tolerance_is_sigmas_of_the_cameras_offset_and_yaw_and_a_bodys_sway():
    from estimator.plausibility import BODY_SWAY_M, LINE_SIGMAS

    z = 30.0  # a band at one depth: its point's yaw error moves it about yaw_std * z across the track
    yaw = np.radians(0.5)
    lim = _line_limits(lateral_offset_std_m=0.1, yaw_std_deg=0.5)
    x_side = 2.45
    r = np.hypot(x_side, z)
    # no range sigma: what is left of the point's lateral sigma, across the track
    sigma = np.sqrt(0.1**2 + (yaw * r * z / r) ** 2 + BODY_SWAY_M**2)
    # (outwards from T2's side: inwards, 1.1 m nearer the camera, lies near where a body on our own track,
    # seen on a curve, has its side: that passes)
    inside = band(x_m=x_side + 0.97 * LINE_SIGMAS * sigma, z0=z, z1=z, n=3, rel_sigma=0.0)
    outside = band(x_m=x_side + 1.03 * LINE_SIGMAS * sigma, z0=z, z1=z, n=3, rel_sigma=0.0)
    assert rejection(inside, WIDE, CAL, lim) is None
    assert rejection(outside, WIDE, CAL, lim)[0] == "lateral"
    # a range sigma rel * r moves the point along its ray: across the track by its share X / r, rel * X in all;
    # at X = x_side + d the limit is d = K sqrt(sigma^2 + rel^2 (x_side + d)^2), a quadratic in d
    rel, k = 0.05, LINE_SIGMAS
    a, b, c = 1 - k**2 * rel**2, -2 * k**2 * rel**2 * x_side, -k**2 * (sigma**2 + rel**2 * x_side**2)
    d = (-b + np.sqrt(b * b - 4 * a * c)) / (2 * a)
    assert rejection(band(x_m=x_side + 0.98 * d, z0=z, z1=z, n=3, rel_sigma=rel), WIDE, CAL, lim) is None
    assert rejection(band(x_m=x_side + 1.02 * d, z0=z, z1=z, n=3, rel_sigma=rel), WIDE, CAL, lim)[0] == "lateral"


def test_a_stock_without_a_body_width_may_have_any_metro_bodys():
    lim = _line_limits()
    for x in (4.0 - 1.25, 4.0 - 1.65):  # 2.5 and 3.3 m wide bodies on T2
        assert rejection(band(x_m=x), STOCK, CAL, lim) is None
    assert rejection(band(x_m=4.0 - 0.6), STOCK, CAL, lim)[0] == "lateral"


def test_a_band_beyond_every_modelled_track_is_judged_by_the_limit_without_a_line():
    lim = _line_limits()
    # T1 and T2 end at chainage 400: a band at 430-440 m ahead lies beyond them (but within the range limit)
    far = band(x_m=2.45, z0=200.0, z1=210.0)
    assert rejection(far, WIDE, CAL, lim) is None
    beyond = band(x_m=2.45 + 2.0, z0=405.0, z1=410.0, rel_sigma=0.001)
    assert rejection(beyond, WIDE, CAL, LIMITS) == rejection(beyond, WIDE, CAL, lim)


def test_on_a_curve_the_side_facing_the_camera_is_judged_where_each_point_is():
    from calib.track_geometry import CameraOnTrack, TrackPath
    from estimator.plausibility import TrackSides

    # a right-hand curve of 300 m; the camera on the outer track T1, T2 4 m inside it
    t1 = TrackPath(0.0, 0.0, 0.0, 0.0, ((400.0, -1 / 300.0),))
    t2 = TrackPath(0.0, -4.0, 0.0, 0.0, ((400.0, -1 / 296.0),))
    cam = CameraOnTrack.on(t1, 0.0)
    sides = TrackSides(cam, (("T1", t1), ("T2", t2)), 0.03, np.radians(0.05))  # a well-measured yaw: a tight check
    for s0 in (60.0, 100.0, 150.0):
        s = np.linspace(s0, s0 + 18.0, 20)
        x, y, h = t2.pose(s)
        nl = np.stack([-np.sin(h), np.cos(h)], -1)  # T2's left normal
        ray = np.stack([x - cam.x_m, y - cam.y_m], -1)
        facing = np.where(np.sum(nl * ray, axis=1)[:, None] < 0, nl, -nl)  # the side the camera sees
        for push, verdict in ((0.0, None), (-1.0, "lateral")):  # (1 m towards the camera: where our own track's car has its side)
            px, py = x + (1.55 + push) * facing[:, 0], y + (1.55 + push) * facing[:, 1]
            X, Z = cam.to_level(px, py)
            r = np.hypot(X, Z)
            # ranged to 0.2 % (on a curve the line of sight crosses the track: a range error moves a point across it)
            det = {"range_m": float(np.median(r)), "range_sigma_m": float(0.002 * np.median(r)), "windows": {},
                   "samples": [{"u": 0.0, "v_top": 0.0, "v_bottom": 1.0, "range_m": float(a), "range_sigma_m": 0.002 * float(a),
                                "x_m": float(b), "z_m": float(c)} for a, b, c in zip(r, X, Z)]}
            why = rejection(det, WIDE, CAL, Limits(None, 0.05, 8.0, line=sides))
            assert (why and why[0]) == verdict, (s0, push, why)


def test_the_length_check_allows_a_share_of_a_car_to_a_little_more_with_the_ranges_sigma():
    # one car's band: 8 spacings of 2.1 m and a window's 1.2 m; no side line: no heading term; 1 % range sigma
    from estimator.plausibility import CAR_LENGTH_TOL, CAR_SHARE_MIN

    nominal = 8 * 2.1 + 1.2
    slack = nominal * 0.01 * LAYOUT_SIGMAS
    lo, hi = CAR_SHARE_MIN * nominal - slack, (1 + CAR_LENGTH_TOL) * nominal + slack
    whole = lambda length: band(windows={"runs": 2, "count": 2, "length_m": length})
    for length in (lo + 0.01, hi - 0.01):
        assert rejection(whole(length), STOCK, CAL, LIMITS) is None
    for length in (lo - 0.01, hi + 0.01):
        assert rejection(whole(length), STOCK, CAL, LIMITS) == (
            "length", f"seen whole, its windows span {length:.1f} m; one car's span {nominal:.1f} m "
                      f"(allowed {lo:.1f}-{hi:.1f} m)")
    assert rejection(band(windows={"runs": 2, "count": 2}), STOCK, CAL, LIMITS) is None  # not whole: no length


def test_a_bands_ground_rays_keep_its_ends_and_an_even_spread_of_at_most_so_many_samples():
    from calib.track_geometry import CameraOnTrack
    from estimator.plausibility import SEED_REL_SIGMA, TrackSides, ground_rays

    cam = CameraOnTrack(5.0, 2.0, 0.0)  # off the origin: level X is ground -y, level Z ground x
    sides = TrackSides(cam, ())
    samples = [{"x_m": 0.1 * k, "z_m": 0.3 + 0.5 * k, "range_m": 10.0 + k} for k in range(100)]
    samples[0]["range_sigma_m"] = 0.25  # the others have none: the seed paper's relative sigma
    gx, gy, ray, r, rs = ground_rays({"samples": samples}, sides, max_points=12)
    idx = np.round(np.linspace(0, 99, 12)).astype(int)
    assert idx[0] == 0 and idx[-1] == 99 and len(gx) == 12
    X = np.array([samples[i]["x_m"] for i in idx])
    Z = np.array([samples[i]["z_m"] for i in idx])
    assert np.allclose(gx, 5.0 + Z) and np.allclose(gy, 2.0 - X)
    assert np.allclose(r, np.hypot(X, Z)) and r[0] == pytest.approx(0.3)  # nearer than a metre: its own distance
    assert np.allclose(ray, np.stack([Z, -X], 1) / np.hypot(X, Z)[:, None])
    assert rs[0] == 0.25 and np.allclose(rs[1:], SEED_REL_SIGMA * np.array([samples[i]["range_m"] for i in idx[1:]]))
    assert len(ground_rays({"samples": samples[:12]}, sides, max_points=12)[0]) == 12  # as many: all of them
