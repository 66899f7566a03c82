"""Sub-pixel corners: the saddle fit on X-junctions of known position, blur and angle; every shipped
target's corners against the renderer's truth; AprilGrid tags the grid completes, and the one it must not."""

import cv2
import numpy as np
import pytest

from calib.aprilgrid import MAX_BIT_ERRORS, read_tag_bits
from calib.config.files import load_target
from calib.detect import detect_corners
from calib.saddle import junction_blur_px, prefilter, prefilter_sigma_px, saddle_refine
from calib.targets import APRILTAG_DICTIONARY, _april_layout
from conftest import SHIPPED_FLEET
from sim.calibration import HARD_CONDITIONS, BoardTexture, hard_view, render_board_view, session_views
from sim.rig import default_rig
from sim.sensor import Sensor, apply_sensor

RIG = default_rig()


def target(name):
    return load_target(SHIPPED_FLEET / "targets" / f"{name}.yaml").model


def x_junction(centre, angles_deg, sigma_px, size=41, ss=8, contrast=100.0, mean=120.0):
    """An X-junction of two straight edges through ``centre`` at ``angles_deg``, blurred by ``sigma_px``,
    integrated over each pixel (``ss`` x ``ss`` samples): float image."""
    n = size * ss
    g = (np.arange(n) + 0.5) / ss - 0.5
    x, y = np.meshgrid(g, g)
    side = np.ones_like(x)
    for a in np.radians(angles_deg):  # each edge anti-aliased over one sample: no quantization of its place
        side *= np.clip((-(x - centre[0]) * np.sin(a) + (y - centre[1]) * np.cos(a)) * ss, -1.0, 1.0)
    img = cv2.GaussianBlur((mean + contrast * side).astype(np.float32), (0, 0), sigma_px * ss)
    return img.reshape(size, ss, size, ss).mean(axis=(1, 3))


@pytest.mark.parametrize("angles, sigma", [((0, 90), 0.8), ((20, 75), 1.2), ((-35, 40), 2.0), ((10, 150), 0.7)])
def test_the_saddle_fit_finds_a_junction_at_a_fraction_of_a_pixel(angles, sigma):
    c = np.array([20.37, 19.71])
    img = x_junction(c, angles, sigma)
    q, ok = saddle_refine(prefilter(img, 5), c + [0.8, -0.6], 5)
    assert ok.all()
    assert np.linalg.norm(q[0] - c) < 0.01


def test_no_saddle_no_corner():
    x = np.arange(41, dtype=np.float32)[None, :].repeat(41, axis=0)
    edge = cv2.GaussianBlur(np.where(x + 0.3 * x.T > 26.0, 200.0, 40.0).astype(np.float32), (0, 0), 1.0)  # one edge
    flat = np.full((41, 41), 90.0, np.float32)
    for img in (edge, flat):
        _, ok = saddle_refine(prefilter(img, 5), np.array([[20.3, 20.4]]), 5)
        assert not ok.any()


def test_a_corner_that_walks_off_beyond_its_window_is_refused():
    c = np.array([20.0, 20.0])
    img = x_junction(c, (0, 90), 1.0)
    _, ok = saddle_refine(prefilter(img, 3), c + [4.5, 4.5], 3)  # started beyond the window: it would walk 6 px
    assert not ok.any()


@pytest.mark.parametrize("sigma", [0.9, 1.6, 3.0])
def test_the_blur_index_reads_the_blur_of_a_square_junction(sigma):
    c = np.array([20.2, 20.6])
    radius = 6
    img = prefilter(x_junction(c, (0, 90), sigma), radius)
    blur = junction_blur_px(img, c[None], radius, prefilter_sigma_px(radius))
    # the pixel's own area adds 1/sqrt(12) px in quadrature
    assert blur[0] == pytest.approx(np.hypot(sigma, 1 / np.sqrt(12)), rel=0.12)


@pytest.mark.parametrize("name", ["checkerboard-11x8", "charuco-10x7", "aprilgrid-6x6"])
def test_corners_of_clean_views_within_two_hundredths_of_a_pixel(name):
    t = target(name)
    tex = BoardTexture(t)
    rng = np.random.default_rng(3)
    errs = []
    for view in session_views(RIG, tex.geometry, "intrinsics", 6, rng, partial_fraction=0.0):
        img, truth = render_board_view(RIG, view, tex, rng)
        d = detect_corners(img, t)
        if d.count == 0:
            continue
        e = d.q_px - truth["q_px"][d.ids]
        if name.startswith("checkerboard") and np.median(np.linalg.norm(e, axis=1)) > 3:
            e = d.q_px - truth["q_px"][::-1][d.ids]  # the board's 180-degree ambiguity
        errs.append(e)
    assert len(errs) >= 2
    e = np.concatenate(errs)
    assert np.sqrt((e**2).sum(axis=1).mean()) <= 0.02
    assert np.abs(e).max() < 0.1


@pytest.mark.parametrize("condition", sorted(HARD_CONDITIONS))
def test_every_tag_of_oblique_dim_and_16_bit_aprilgrid_views(condition):
    t = target("aprilgrid-6x6")
    tex = BoardTexture(t)
    rng = np.random.default_rng(21)
    for _ in range(2):
        view, sensor = hard_view(RIG, tex.geometry, condition, rng)
        img, truth = render_board_view(RIG, view, tex, rng, sensor=sensor)
        assert img.dtype == (np.uint16 if condition == "raw16" else np.uint8)
        d = detect_corners(img, t)
        assert d.tags >= 35
        assert np.linalg.norm(d.q_px - truth["q_px"][d.ids], axis=1).max() < 0.3  # no tag put in a wrong place


def test_a_tag_whose_bits_are_not_its_own_is_not_completed():
    t = target("aprilgrid-6x6")
    tex = BoardTexture(t)
    x0, y0 = _april_layout(t)[14]
    bits = 6 + 2 * t.tagBorderBits
    inner = t.tagSize * t.tagBorderBits / bits
    c0, r0 = tex.board_to_texel(np.array([x0 + inner, y0 + inner])).astype(int) + 3
    c1, r1 = tex.board_to_texel(np.array([x0 + t.tagSize - inner, y0 + t.tagSize - inner])).astype(int) - 3
    tex.image[r0:r1, c0:c1] = 1.0  # tag 14's data bits painted white: its border and corners are intact
    rng = np.random.default_rng(8)
    view, sensor = hard_view(RIG, tex.geometry, "oblique", rng)
    img, _ = render_board_view(RIG, view, tex, rng, sensor=sensor)
    d = detect_corners(img, t)
    assert set(range(56, 60)).isdisjoint(d.ids)  # tag 14's corners (4 x 14 ...)
    assert d.tags >= 33


def test_tag_bits_read_through_true_corners_are_the_code():
    t = target("aprilgrid-6x6")
    tex = BoardTexture(t)
    rng = np.random.default_rng(2)
    view = session_views(RIG, tex.geometry, "intrinsics", 1, rng, partial_fraction=0.0)[0]
    img, truth = render_board_view(RIG, view, tex, rng)
    d = cv2.aruco.getPredefinedDictionary(APRILTAG_DICTIONARY)
    seen = 0
    for tag in range(36):
        q = truth["q_px"][4 * tag:4 * tag + 4]
        if not truth["visible"][4 * tag:4 * tag + 4].all():
            continue
        bits = read_tag_bits(img.astype(np.float32), q, d.markerSize, t.tagBorderBits)
        code = cv2.aruco.Dictionary.getBitsFromByteList(d.bytesList[tag:tag + 1], d.markerSize)
        assert int((bits != code).sum()) <= MAX_BIT_ERRORS
        other = cv2.aruco.Dictionary.getBitsFromByteList(d.bytesList[(tag + 1) % 36:(tag + 1) % 36 + 1], d.markerSize)
        assert int((bits != other).sum()) > MAX_BIT_ERRORS
        seen += 1
    assert seen >= 20


def test_a_12_bit_sensor_writes_16_bit_files_up_to_4095():
    rng = np.random.default_rng(0)
    img = apply_sensor(np.full((20, 20), 0.5, np.float32), Sensor(bits=12, gamma=1.0, noise=False, vignetting=0.0), rng)
    assert img.dtype == np.uint16
    assert int(img.max()) == int(img.min()) == round(0.5 * 4095)
    with pytest.raises(ValueError, match="bits"):
        apply_sensor(np.zeros((2, 2), np.float32), Sensor(bits=17), rng)


def test_a_junction_blurred_beyond_the_table_reads_as_its_end_not_as_unknown():
    c = np.array([20.0, 20.0])
    radius = 2
    img = prefilter(x_junction(c, (0, 90), 9.0, size=61), radius)
    blur = junction_blur_px(img, c[None] + 10, radius, prefilter_sigma_px(radius))
    assert np.isfinite(blur[0]) and blur[0] >= 6.0
