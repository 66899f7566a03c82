"""A frame's light and glare (estimator.conditions), on made frames whose levels are known."""

from __future__ import annotations

import numpy as np
import pytest

from estimator.conditions import BRIGHT_MEDIAN, GLARE_SHARE, SATURATED, frame_conditions


def test_the_brightest_channels_median_tells_bright_from_dark():
    img = np.zeros((720, 1280, 3), np.uint8)
    img[..., 2] = BRIGHT_MEDIAN  # a red scene at the threshold: bright (its brightest channel counts)
    c = frame_conditions(img)
    assert c == {"light": "bright", "median_level": float(BRIGHT_MEDIAN), "saturated_share": 0.0, "glare": False}
    img[..., 2] = BRIGHT_MEDIAN - 1
    assert frame_conditions(img)["light"] == "dark"
    assert frame_conditions(img[..., 2])["median_level"] == BRIGHT_MEDIAN - 1  # a grey frame as it is


def test_glare_is_a_share_of_saturated_pixels_at_least_the_limit():
    img = np.full((720, 1280), 20, np.uint8)
    rows = 90  # the samples are every 8th pixel: 90 rows of 160 samples
    k = int(np.ceil(GLARE_SHARE * rows))  # sample rows saturated to reach the share
    img[: 8 * k] = SATURATED
    c = frame_conditions(img)
    assert c["glare"] is True and c["saturated_share"] == pytest.approx(k / rows, abs=1e-4)
    img[: 8 * k] = SATURATED - 1  # just below saturation: no glare
    assert frame_conditions(img)["glare"] is False and frame_conditions(img)["saturated_share"] == 0.0
    img[: 8 * (k - 1)] = SATURATED  # one sample row short of the share
    img[8 * (k - 1): 8 * k] = 20
    assert (k - 1) / rows < GLARE_SHARE and frame_conditions(img)["glare"] is False


def test_the_measures_are_taken_per_pixel_and_given_to_their_stated_precision():
    img = np.zeros((720, 1280, 3), np.uint8)
    img[:, :, 2] = 10
    img[:, 640:, 2] = 11  # half the samples at 10, half at 11: the median is 10.5, given to 0.1
    img[0, 640] = 255  # one saturated sample (on the 11 side) of 90 x 160: a share given to 4 decimals, 0.0001
    c = frame_conditions(img)
    assert c["median_level"] == 10.5 and c["saturated_share"] == 0.0001 and c["light"] == "dark"
    # glare from exactly the share: 8 % of the 14,400 samples
    grey = np.full((720, 1280), 20, np.uint8)
    n = int(round(GLARE_SHARE * 90 * 160))
    rows, rest = divmod(n, 160)
    grey[: 8 * rows: 8, ::8] = SATURATED
    grey[8 * rows, : 8 * rest: 8] = SATURATED
    c = frame_conditions(grey)
    assert c["saturated_share"] == pytest.approx(GLARE_SHARE, abs=1e-9) and c["glare"] is True
