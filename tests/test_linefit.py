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
