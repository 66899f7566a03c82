"""Total-least-squares line fits: steep lines, outliers, failures."""

import numpy as np
import pytest

from calib.linefit import FitFailure, _median, fit_line_robust, fit_line_tls
from calib.shapes import ShapeError


def line_points(angle_deg, n=200, noise=0.1, rng=None):
    rng = rng or np.random.default_rng(0)
    t = np.linspace(-40, 40, n)
    d = np.array([np.cos(np.radians(angle_deg)), np.sin(np.radians(angle_deg))])
    return np.array([300.0, 200.0]) + t[:, None] * d + rng.normal(0, noise, size=(n, 2)), d


@pytest.mark.parametrize("angle", [0.0, 30.0, 85.0, 89.5, 90.0, 91.0])
def test_tls_recovers_direction_of_steep_lines(angle):
    p, d = line_points(angle)
    fit = fit_line_tls(p)
    err = np.degrees(np.arccos(min(1.0, abs(float(fit.direction @ d)))))
    assert err < 0.1 and abs(fit.rms - 0.1) < 0.03


def test_robust_fit_rejects_outliers():
    rng = np.random.default_rng(2)
    p, d = line_points(88.0, rng=rng)
    bad = rng.choice(len(p), 30, replace=False)
    p[bad] += rng.normal(0, 15, size=(30, 2))
    plain = fit_line_tls(p)
    robust = fit_line_robust(p)
    assert robust and (~robust.inliers[bad]).mean() > 0.8
    err = lambda f: np.degrees(np.arccos(min(1.0, abs(float(f.direction @ d)))))
    assert err(robust) < 0.1 < err(plain)
    assert np.abs(robust.distances(p[robust.inliers])).max() < 1.0


def test_failures_are_falsy_with_reasons():
    f = fit_line_tls([[1.0, 1.0]])
    assert isinstance(f, FitFailure) and not f and f.reason == "need at least 2 finite points, got 1"
    f = fit_line_tls([[1.0, 1.0], [1.0, 1.0], [1.0, 1.0]])
    assert not f and f.reason == "points coincide: no direction"
    f = fit_line_tls([[np.nan, 1.0], [1.0, 2.0]])
    assert not f
    with pytest.raises(ShapeError):
        fit_line_tls(np.zeros((5, 3)))
    with pytest.raises(ValueError, match="weights: expected 3 values"):
        fit_line_tls(np.zeros((3, 2)), weights=[1.0, 2.0])


def test_the_robust_loops_median_is_numpys():
    rng = np.random.default_rng(3)
    for n in (1, 2, 3, 10, 11, 256, 257):
        a = rng.normal(size=n)
        assert _median(a) == float(np.median(a))
        assert _median(np.sort(a)[::-1].copy()) == float(np.median(a))


# ------------------------------------------------------------ against a second method


def _reference_tls(p, w):
    """Weighted principal axis by numpy's eigensolver: centroid, unit direction, weighted RMS offset."""
    c = (w[:, None] * p).sum(0) / w.sum()
    d = p - c
    cov = (w[:, None, None] * d[:, :, None] * d[:, None, :]).sum(0) / w.sum()
    vec = np.linalg.eigh(cov)[1][:, 1]
    vec = vec if vec[np.argmax(np.abs(vec))] > 0 else -vec
    off = d @ np.array([-vec[1], vec[0]])
    return c, vec, np.sqrt((w * off**2).sum() / w.sum())


@pytest.mark.parametrize("angle", [-70.0, -20.0, 10.0, 60.0, 100.0, 135.0])
def test_weighted_tls_is_the_weighted_principal_axis(angle):
    rng = np.random.default_rng(7)
    p, _ = line_points(angle, n=60, noise=0.5, rng=rng)
    w = rng.uniform(0.2, 3.0, len(p))
    fit = fit_line_tls(p, weights=w)
    c, vec, rms = _reference_tls(p, w)
    np.testing.assert_allclose(fit.point, c, atol=1e-9)
    np.testing.assert_allclose(fit.direction, vec, atol=1e-9)
    assert fit.rms == pytest.approx(rms, rel=1e-9)
    assert fit.inliers.shape == (60,) and fit.inliers.all()
    # unweighted is not the same line: the weights are used
    assert np.abs(fit_line_tls(p).point - c).max() > 1e-3
    # the normal is the direction turned by +90 degrees, distances signed along it
    assert fit.normal == pytest.approx([-fit.direction[1], fit.direction[0]])
    q = fit.point + 2.5 * fit.normal
    assert float(fit.distances(q)) == pytest.approx(2.5)


def test_direction_sign_puts_the_larger_component_positive():
    for pts in ([[0.0, 0.0], [-1.0, -0.2]], [[0.0, 0.0], [0.2, -1.0]], [[0.0, 0.0], [-1.0, 0.3]]):
        d = fit_line_tls(pts).direction
        assert d[np.argmax(np.abs(d))] > 0 and np.linalg.norm(d) == pytest.approx(1.0)


def test_points_that_are_not_usable_are_left_out_and_marked():
    p = np.array([[0.0, 0.0], [1.0, 1.0], [np.nan, 5.0], [2.0, 2.0], [3.0, 10.0], [4.0, 4.0]])
    w = np.array([1.0, 1.0, 1.0, 1.0, 0.0, 1.0])  # a zero weight drops the point, as a NaN does
    fit = fit_line_tls(p, weights=w)
    assert fit.inliers.tolist() == [True, True, False, True, False, True]
    assert fit.rms == pytest.approx(0.0, abs=1e-12)
    np.testing.assert_allclose(fit.direction, [np.sqrt(0.5), np.sqrt(0.5)])
    assert fit_line_tls(p[:2])  # two points make a line
    f = fit_line_tls([[0.0, 0.0], [1.0, 1.0]], weights=[1.0, -1.0])
    assert not f and f.reason == "need at least 2 finite points, got 1"
    # int weights and points are taken as floats
    g = fit_line_tls(np.array([[0, 0], [2, 1], [4, 2]]), weights=np.array([1, 2, 1]))
    np.testing.assert_allclose(g.point, [2.0, 1.0])


def test_a_tiny_but_real_spread_is_a_line_and_coincident_points_are_not():
    assert fit_line_tls([[0.0, 0.0], [1e-6, 0.0]])  # spread 2.5e-13 px^2: a direction exists
    assert not fit_line_tls([[5.0, 5.0], [5.0, 5.0 + 1e-12]])


def test_shape_errors_name_the_argument():
    with pytest.raises(ShapeError, match=r"^points: expected shape \(\.\.\., 2\)"):
        fit_line_tls(np.zeros((4, 3)))
    with pytest.raises(ShapeError, match=r"^points: expected shape \(\.\.\., 2\)"):
        fit_line_robust(np.zeros((4, 3)))
    fit = fit_line_tls([[0.0, 0.0], [1.0, 0.0]])
    with pytest.raises(ShapeError, match=r"^points: "):
        fit.distances(np.zeros(3))
    # (..., 2) input of any leading shape is fitted as a list of points
    grid = np.stack(np.meshgrid(np.arange(4.0), [0.0, 0.0]), -1)  # (2, 4, 2), all on y = 0
    assert fit_line_robust(grid).direction == pytest.approx([1.0, 0.0])
    assert fit_line_tls(grid).inliers.shape == (8,)


# ------------------------------------------------------------ the robust loop's rules


def _symmetric_line(offsets):
    """Pairs of points at x = 0..N-1, at y = +offset and -offset: whatever is kept, the TLS line is y = 0."""
    off = np.asarray(offsets, float)
    x = np.repeat(np.arange(len(off), dtype=float), 2)
    y = np.stack([off, -off], -1).ravel()
    return np.stack([x, y], -1)


def test_points_beyond_three_robust_sigmas_are_dropped_and_those_inside_kept():
    # residuals 0.1 (x 32), a pair at 0.5 and a pair at 0.4: MAD 0.1, threshold 3 * 1.4826 * 0.1 = 0.445
    # (4 robust sigmas, 0.593, would keep the 0.5 pair)
    off = [0.1] * 8 + [0.5] + [0.1] * 8 + [0.4]
    p = _symmetric_line(off)
    fit = fit_line_robust(p, start=np.ones(len(p), bool))
    r = np.abs(p[:, 1])
    assert fit.inliers.tolist() == (r <= 3 * 1.4826 * 0.1).tolist()
    assert fit.inliers.sum() == len(p) - 2 and fit.rms == pytest.approx(np.sqrt((32 * 0.01 + 2 * 0.16) / 34), rel=1e-6)
    assert fit.direction == pytest.approx([1.0, 0.0])


def test_the_threshold_floor_keeps_points_of_an_exact_line():
    # residuals all 1e-4 but one at 0.04: MAD 1e-4, yet the 0.05 px floor keeps 0.04
    off = [1e-4] * 10 + [0.04]
    p = _symmetric_line(off)
    assert fit_line_robust(p, start=np.ones(len(p), bool)).inliers.all()
    off = [1e-4] * 10 + [0.06]
    assert fit_line_robust(_symmetric_line(off), start=np.ones(22, bool)).inliers.sum() == 20


def test_a_given_threshold_is_inclusive_and_replaces_the_robust_one():
    p = _symmetric_line([0.0] * 6 + [0.25, 0.5])
    fit = fit_line_robust(p, threshold_px=0.25, start=np.ones(len(p), bool))
    assert fit.inliers.tolist() == (np.abs(p[:, 1]) <= 0.25).tolist()
    assert fit.inliers.sum() == len(p) - 2


def test_a_start_set_is_followed_and_a_wrong_sized_one_ignored():
    rng = np.random.default_rng(4)
    x = np.arange(30.0)
    a = np.stack([x, 0.02 * rng.normal(size=30)], -1)  # 30 points on y = 0
    b = np.stack([x[:12], 10.0 + 0.02 * rng.normal(size=12)], -1)  # 12 on y = 10
    p = np.r_[a, b]
    free = fit_line_robust(p)
    assert free.inliers[:30].all() and not free.inliers[30:].any()  # least median: the majority line
    start = np.r_[np.zeros(30, bool), np.ones(12, bool)]
    chosen = fit_line_robust(p, start=start)
    assert chosen.inliers.tolist() == start.tolist() and chosen.point[1] == pytest.approx(10.0, abs=0.05)
    wrong = fit_line_robust(p, start=np.ones(5, bool))
    assert wrong.inliers.tolist() == free.inliers.tolist()
    # a start with fewer than 2 usable points is no start
    lone = np.zeros(42, bool)
    lone[35] = True
    assert fit_line_robust(p, start=lone).inliers.tolist() == free.inliers.tolist()


def test_below_five_points_the_loop_starts_from_all_of_them():
    p = np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0], [3.0, 3.0]])
    # from all four, the far point tilts the first line; the loop cannot shed it: it ends with all
    fit = fit_line_robust(p)
    assert fit.inliers.sum() >= 3
    p5 = np.r_[p[:3], [[4.0, 0.0], [3.0, 3.0]]]
    fit5 = fit_line_robust(p5)  # from five on, the least-median start drops the far point at once
    assert fit5.inliers.tolist() == [True, True, True, True, False] and fit5.rms == pytest.approx(0.0, abs=1e-9)


def test_min_inliers_and_weights_in_the_robust_loop():
    p = _symmetric_line([0.0] * 5 + [3.0])
    fit = fit_line_robust(p, threshold_px=0.1, start=np.ones(12, bool), min_inliers=10)
    assert fit and fit.inliers.sum() == 10
    f = fit_line_robust(p, threshold_px=0.1, start=np.ones(12, bool), min_inliers=11)
    assert not f and f.reason == "only 10 inliers left, need 11"
    # weights: a zero weight leaves a point out of the fit, not out of the inlier test
    w = np.ones(12)
    w[[0, 1]] = 0.0
    g = fit_line_robust(p, threshold_px=0.1, start=np.r_[np.ones(10, bool), False, False], weights=w)
    assert g.inliers.tolist() == [True] * 10 + [False, False] and g.point == pytest.approx([2.5, 0.0])
    h = fit_line_robust(p[:3], weights=[1.0, 0.0, 0.0], start=np.ones(3, bool))
    assert not h and h.reason == "need at least 2 finite points, got 1"
    # a NaN point is never an inlier
    q = np.r_[p, [[np.nan, 0.0]]]
    assert not fit_line_robust(q, threshold_px=0.1).inliers[-1]


def test_the_loop_stops_when_the_inliers_settle_and_reports_the_last_fit():
    rng = np.random.default_rng(9)
    p, d = line_points(30.0, n=80, noise=0.2, rng=rng)
    p[::9] += 6.0 * np.array([-d[1], d[0]])
    fit = fit_line_robust(p)
    ref = fit_line_tls(p[fit.inliers])
    np.testing.assert_allclose(fit.point, ref.point, atol=1e-9)
    np.testing.assert_allclose(fit.direction, ref.direction, atol=1e-9)
    assert fit.rms == pytest.approx(ref.rms, rel=1e-9)
    assert not fit.inliers[::9].any() and fit.inliers.sum() == 80 - len(p[::9])
    one = fit_line_robust(p, max_iterations=1)
    assert one.inliers.sum() > 0


def test_the_coincidence_tolerance_is_on_the_larger_scatter_eigenvalue():
    """Two points a distance d apart scatter d^2 / 4 along their line: a line from 1e-18 px^2 on."""
    for direction in ([1.0, 0.0], [0.0, 1.0], [np.sqrt(0.5), np.sqrt(0.5)]):
        u = np.array(direction)
        assert not fit_line_tls([u * 0.0, u * 1.8e-9])  # 0.81e-18: coincide
        fit = fit_line_tls([u * 0.0, u * 2.2e-9])  # 1.21e-18: a line, along u
        assert fit and np.allclose(np.abs(fit.direction), np.abs(u))
    assert fit_line_tls([[0.0, 0.0], [0.0, 1.0]]).direction == pytest.approx([0.0, 1.0])
    # on the diagonal the eigenvalue is 0.5 (sxx + syy) + |sxy|: 0.90e-18 coincides
    u = np.array([np.sqrt(0.5), np.sqrt(0.5)])
    assert not fit_line_tls([u * 0.0, u * 1.9e-9])


def test_the_least_median_start_is_the_line_most_points_lie_on():
    from calib.linefit import _lmeds_inliers

    rng = np.random.default_rng(11)
    x = np.arange(40.0)
    on = np.stack([x, 0.5 * x + 3.0], -1)  # 40 points exactly on a line
    off = rng.uniform([0, -40], [40, 60], size=(25, 2))
    off = off[np.abs(off[:, 1] - (0.5 * off[:, 0] + 3.0)) > 1.0]  # every outlier at least 1 px off it
    p = np.r_[on, off]
    keep = np.ones(len(p), bool)
    start = _lmeds_inliers(p, keep, None)  # median residual 0: the 0.05 px floor
    assert start.tolist() == [True] * 40 + [False] * len(off)
    # a given threshold is the start's threshold
    near = np.r_[on, [[10.0, 8.0 + 0.6 / np.cos(np.arctan(0.5))]]]  # 0.6 px off the line
    assert _lmeds_inliers(near, np.ones(41, bool), 1.0)[-1]
    assert not _lmeds_inliers(near, np.ones(41, bool), None)[-1]
    # points not kept are never in the start
    k2 = keep.copy()
    k2[:5] = False
    s2 = _lmeds_inliers(p, k2, None)
    assert not s2[:5].any() and s2[5:40].all() and not s2[40:].any()



def test_two_points_make_a_robust_line_and_a_start_of_two_is_followed():
    fit = fit_line_robust([[0.0, 0.0], [2.0, 1.0]])
    assert fit and fit.inliers.tolist() == [True, True] and fit.rms == pytest.approx(0.0, abs=1e-12)
    p = np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 5.0], [3.0, 5.0], [4.0, 5.0], [5.0, 5.0]])
    start = np.array([True, True, False, False, False, False])
    got = fit_line_robust(p, start=start, threshold_px=0.1)
    assert got.inliers.tolist() == start.tolist() and got.direction == pytest.approx([1.0, 0.0])
    # a start given as 0 / 1 numbers is a mask like a boolean one (not a list of indices)
    got_int = fit_line_robust(p, start=[1, 1, 0, 0, 0, 0], threshold_px=0.1)
    assert got_int.inliers.tolist() == start.tolist()
    got_last = fit_line_robust(p, start=[0, 0, 0, 0, 1, 1], threshold_px=0.1)
    assert got_last.inliers.tolist() == [False, False, True, True, True, True] and got_last.point[1] == pytest.approx(5.0)


def test_the_last_iterations_inliers_are_checked_against_min_inliers_too():
    p = _symmetric_line([0.0] * 5 + [3.0])
    f = fit_line_robust(p, threshold_px=0.1, start=np.ones(12, bool), min_inliers=11, max_iterations=1)
    assert not f and f.reason == "only 10 inliers left, need 11"


def test_at_least_one_iteration_is_asked_for():
    with pytest.raises(ValueError, match=r"^max_iterations: must be at least 1, got 0$"):
        fit_line_robust([[0.0, 0.0], [1.0, 1.0], [2.0, 2.0]], max_iterations=0)


def test_float32_weights_are_summed_in_float64():
    rng = np.random.default_rng(16)
    p, _ = line_points(35.0, n=1000, noise=0.3, rng=rng)
    w = rng.uniform(0.1, 5.0, 1000).astype(np.float32)
    for fit in (lambda ww: fit_line_tls(p, weights=ww), lambda ww: fit_line_robust(p, weights=ww, threshold_px=5.0)):
        a, b = fit(w), fit(w.astype(np.float64))
        np.testing.assert_allclose(a.point, b.point, rtol=1e-13)
        assert a.rms == pytest.approx(b.rms, rel=1e-12)


def test_a_given_threshold_that_keeps_only_the_least_median_pair_starts_from_that_pair():
    """Six points on no line, a 0.1 px threshold: the start is the best candidate's two points,
    and the loop keeps them (starting from all six instead, no point lies within 0.1 px)."""
    p = np.array([[0.0, 0.0], [10.0, 3.0], [3.0, 9.0], [7.0, -4.0], [-5.0, 6.0], [12.0, 11.0]])
    fit = fit_line_robust(p, threshold_px=0.1)
    assert fit and fit.inliers.sum() == 2 and fit.rms == pytest.approx(0.0, abs=1e-9)
