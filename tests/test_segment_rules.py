"""Two rules of the estimator (estimator/pipeline.py), each with inputs whose outcome it decides.

- Occlusion gaps: a band's columns from its first window to its last get
  samples, the gaps between windows included, except a gap far longer than
  the others (an occluder: over 3 typical gaps and 2 typical window widths).
- Fragments: neighbouring detections whose ground points lie on one side
  line and that together span no more than the stock's band length are one
  car (a pillar in front): joined and ranged as one.
"""

import numpy as np
import pytest

from estimator.bandgeometry import Calibration
from estimator.pipeline import Estimator, EstimatorSettings, _keep_columns
from estimator.segment import ClassicalSegmenter
from estimator.stock import StockCandidate
from sim.presets import _front_for_band_range
from sim.rig import default_rig
from sim.scene import Occluder, Scene, TrainGeometry, Track
from sim.turnout import render_scene


def _windows(runs, n):
    """A column flag array of length n, True on the [a, b) runs."""
    w = np.zeros(n, bool)
    for a, b in runs:
        w[a:b] = True
    return w


def test_a_gap_far_longer_than_the_others_is_left_out():
    # windows 8 columns wide, 4 apart, and 28 dark columns in the middle: over max(3 x 4, 2 x 8) = 16
    runs = [(0, 8), (12, 20), (24, 32), (60, 68), (72, 80), (84, 92)]
    keep, got_runs, occluded = _keep_columns(np.arange(100), _windows(runs, 100))
    want = np.zeros(100, bool)
    want[0:32] = want[60:92] = True  # the gaps between windows kept, the occluded stretch and the end not
    assert np.array_equal(keep, want)
    assert occluded and [tuple(map(int, r)) for r in got_runs] == runs


def test_gaps_like_the_others_keep_their_samples():
    # the long gap is 14 columns, under 16: the band's columns from the first window to the last, every one
    runs = [(0, 8), (12, 20), (24, 32), (46, 54), (58, 66)]
    keep, _, occluded = _keep_columns(np.arange(70), _windows(runs, 70))
    assert not occluded
    assert np.array_equal(keep, np.arange(70) < 66)


def test_one_dark_column_inside_a_window_is_no_gap():
    # a mullion (one column) in each window: still 3 windows, and the 30-column stretch after them occluded
    w = _windows([(0, 8), (12, 20), (24, 32), (62, 70)], 72)
    w[[4, 16, 28]] = False
    keep, runs, occluded = _keep_columns(np.arange(72), w)
    assert len(runs) == 4 and occluded
    assert keep[:32].all() and not keep[32:62].any() and keep[62:70].all()


RIG = default_rig(8.0)
GEOMETRY = TrainGeometry(window_height_m=0.793)
TRACK = Track(4.0, 0.0, 0.0)  # the adjacent track, 4 m to the right


@pytest.fixture(scope="module")
def pillar_frame():
    """One car whose band centre is 30 m away, a 2.4 m wide pillar (x = 2 m) hiding about 6 m of its middle."""
    front = _front_for_band_range(GEOMETRY, TRACK, 30.0)
    centre_z = front - GEOMETRY.car_length_m / 2
    k = 2.0 / (TRACK.x_m - GEOMETRY.body_width_m / 2)  # from the side (x = 2.45 m) to the pillar's plane (x = 2 m)
    pillar = Occluder(2.0, (centre_z - 3.0) * k, 2.0, (centre_z + 3.0) * k)
    scene = Scene(GEOMETRY, TRACK, front_m=front, n_cars=1, occluders=(pillar,), seed=5)
    return render_scene(RIG, scene, np.random.default_rng(1), ss=1)


def test_a_car_split_by_a_pillar_is_one_detection_without_the_hidden_columns(pillar_frame):
    truth, = pillar_frame.instances
    cols = truth["columns"]
    hidden = [int(c["u"]) for c in cols[1:-1] if not c["edges_visible"]]  # inside the band: the pillar's
    assert len(hidden) > 40 and hidden == list(range(hidden[0], hidden[-1] + 1))
    true_range = {int(c["u"]): c["range_m"] for c in cols if c["edges_visible"]}
    # the segmenter sees two pieces, one each side of the pillar
    pieces = sorted(ClassicalSegmenter().segment(pillar_frame.image), key=lambda i: i.box[0])
    assert len(pieces) == 2
    assert pieces[0].box[2] <= hidden[0] + 2 and pieces[1].box[0] >= hidden[-1] - 2
    stock = (StockCandidate.of("mtr-m-train-twl", GEOMETRY),)
    est = Estimator(EstimatorSettings(Calibration(RIG.camera, RIG.pitch_rad, RIG.roll_rad), stock), ClassicalSegmenter())
    dets = est.process(pillar_frame.image).detections
    assert len(dets) == 1  # the pieces joined: one car
    u = np.array([s["u"] for s in dets[0]["samples"]]).astype(int)
    assert u.min() < hidden[0] - 20 and u.max() > hidden[-1] + 20  # samples both sides of the pillar
    # none behind the pillar (the columns next to its edges may still show a window's edge)
    assert not np.isin(u, hidden[2:-2]).any()
    err = [s["range_m"] - true_range[int(s["u"])] for s in dets[0]["samples"] if int(s["u"]) in true_range]
    assert len(err) > 0.9 * len(u) and np.max(np.abs(err)) < 0.1  # ranged as one band, to centimetres
