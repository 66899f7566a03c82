"""Car tracks grouped into trains (estimator.trains): which cars are one train, and train ids kept across frames."""

from __future__ import annotations

import numpy as np
import pytest

from estimator.tracking import TRAIN_LATERAL_M, TRAIN_SPAN_M, CarTrack
from estimator.trains import LINK_M, SPEED_TOL_MPS, TrainGrouper, group_cars


def car(tid, s, v=-8.0, line_track="T2", lateral=1.55, confirmed=True, speed_sigma=0.1):
    return CarTrack(tid, line_track, np.array([s, v]), np.diag([0.25, speed_sigma**2]), lateral, 0.01, 0.0, [0, 1, 2],
                    confirmed=confirmed)


def ids(groups):
    return sorted(sorted(t.track_id for t in g) for g in groups)


def test_cars_on_one_line_track_side_line_and_speed_within_a_link_are_one_train():
    # a three-car train (22.8 m pitch) on T2 and, 200 m on, another; a car on T1 beside the first; a tentative one
    cars = [car(0, 100.0), car(1, 122.8), car(2, 145.6), car(3, 345.6), car(4, 368.4),
            car(5, 122.8, line_track="T1"), car(6, 168.4, confirmed=False)]
    assert ids(group_cars(cars)) == [[0, 1, 2], [3, 4], [5]]
    # an unseen car between two leaves them one train within LINK_M (two pitches), not beyond it
    assert ids(group_cars([car(0, 100.0), car(2, 100.0 + LINK_M - 0.1)])) == [[0, 2]]
    assert ids(group_cars([car(0, 100.0), car(2, 100.0 + LINK_M + 0.1)])) == [[0], [2]]
    # sides on another side line (a car of a train on a parallel line track's other side), or speeds apart
    assert ids(group_cars([car(0, 100.0), car(1, 122.8, lateral=1.55 + TRAIN_LATERAL_M + 0.01)])) == [[0], [1]]
    assert ids(group_cars([car(0, 100.0), car(1, 122.8, lateral=1.55 + TRAIN_LATERAL_M - 0.01)])) == [[0, 1]]
    tol = SPEED_TOL_MPS + 2 * np.sqrt(2 * 0.1**2)
    assert ids(group_cars([car(0, 100.0), car(1, 122.8, v=-8.0 + tol + 0.01)])) == [[0], [1]]
    assert ids(group_cars([car(0, 100.0), car(1, 122.8, v=-8.0 + tol - 0.01)])) == [[0, 1]]
    # each group runs by increasing chainage whatever order the tracks come in
    (g,) = group_cars([car(2, 145.6), car(0, 100.0), car(1, 122.8)])
    assert [t.track_id for t in g] == [0, 1, 2]


def test_a_chain_longer_than_a_train_is_cut_at_its_widest_gaps():
    # seven cars 22.8 m apart but a 40 m gap after the third: 40 + 6 pitches... spans 176.8 m > TRAIN_SPAN_M
    s = [100.0, 122.8, 145.6, 185.6, 208.4, 231.2, 254.0]
    assert s[-1] - s[0] > TRAIN_SPAN_M
    assert ids(group_cars([car(k, x) for k, x in enumerate(s)])) == [[0, 1, 2], [3, 4, 5, 6]]


def test_a_train_keeps_its_id_through_cars_coming_and_going_and_a_split_gets_a_new_one():
    g = TrainGrouper()
    (a,) = g.update([car(0, 100.0), car(1, 122.8)])
    assert (a.train_id, a.cars, a.line_track) == (0, (0, 1), "T2") and a.centres_m == (100.0, 122.8)
    # a third car joins, the first is lost: the same train
    cars = [car(1, 121.0), car(2, 143.8)]
    (b,) = g.update(cars)
    assert b.train_id == 0 and b.cars == (1, 2) and [t.train_id for t in cars] == [0, 0]
    # a second train appears far off: a new id; a tentative track belongs to none
    cars = [car(1, 120.0), car(2, 142.8), car(7, 400.0), car(8, 150.0, confirmed=False)]
    trains = g.update(cars)
    assert [(t.train_id, t.cars) for t in trains] == [(0, (1, 2)), (1, (7,))]
    assert [t.train_id for t in cars] == [0, 0, 1, None]
    # the first train seen as two (its cars' speeds part): the larger part keeps its id... here equal: the older
    # id goes to one, the other gets a new id, never an old one
    cars = [car(1, 119.0), car(2, 141.8, v=-3.0), car(7, 399.0)]
    trains = g.update(cars)
    got = {t.cars: t.train_id for t in trains}
    assert got[(7,)] == 1 and sorted([got[(1,)], got[(2,)]]) == [0, 2]
    # an id is never used twice: a train gone and a new one later gets a fresh id
    assert [t.train_id for t in g.update([])] == [] and g.update([car(9, 50.0)])[0].train_id == 3


def test_a_trains_state_is_json_ready_with_its_median_speed():
    g = TrainGrouper()
    (t,) = g.update([car(0, 100.0, v=-8.0), car(1, 122.8, v=-8.4), car(2, 145.6123456, v=-8.2)])
    assert t.state() == {"id": 0, "line_track": "T2", "cars": [0, 1, 2], "centres_m": [100.0, 122.8, 145.612],
                         "speed_mps": pytest.approx(-8.2)}


def test_the_links_limits_hold_at_their_bounds_and_a_long_chain_is_cut_at_its_widest_gap():
    # exactly at each limit still coupled (values exact in binary): sides 0.5 m apart, centres 60 m, speeds 1 m/s
    # apart with no speed doubt; a chain exactly TRAIN_SPAN_M long is not cut
    assert ids(group_cars([car(0, 100.0, lateral=1.5), car(1, 120.0, lateral=1.5 + TRAIN_LATERAL_M)])) == [[0, 1]]
    assert ids(group_cars([car(0, 100.0), car(1, 100.0 + LINK_M)])) == [[0, 1]]
    assert ids(group_cars([car(0, 100.0, v=-8.0, speed_sigma=0.0), car(1, 120.0, v=-8.0 + SPEED_TOL_MPS, speed_sigma=0.0)])) \
        == [[0, 1]]
    assert ids(group_cars([car(k, 100.0 + 40.0 * k) for k in range(4)])) == [[0, 1, 2, 3]]  # 120 m
    # the widest gap last: the chain loses its last car only
    s = [100.0, 122.0, 145.0, 167.0, 190.0, 240.0]
    assert ids(group_cars([car(k, x) for k, x in enumerate(s)])) == [[0, 1, 2, 3, 4], [5]]


def test_a_split_train_leaves_its_id_with_its_larger_part_and_merged_trains_keep_the_older_id():
    g = TrainGrouper()
    g.update([car(1, 100.0), car(2, 122.8), car(3, 145.6)])
    # its first car's speed parts from the others: the two cars keep id 0, the one a new id
    trains = g.update([car(1, 100.0, v=-3.0), car(2, 122.8), car(3, 145.6)])
    assert {t.cars: t.train_id for t in trains} == {(1,): 1, (2, 3): 0}
    # two trains seen as one (an equal share of each): the older id
    g = TrainGrouper()
    g.update([car(1, 100.0), car(2, 300.0)])
    (t,) = g.update([car(1, 100.0), car(2, 140.0)])
    assert t.train_id == 0 and t.cars == (1, 2)


def test_a_trains_speed_is_its_cars_median_and_its_state_is_rounded_to_a_millimetre():
    g = TrainGrouper()
    (t,) = g.update([car(0, 100.0, v=-8.0), car(1, 122.8, v=-8.6), car(2, 145.6, v=-8.4), car(3, 168.4, v=-8.12345)])
    # four speeds: the upper of the two middle ones (-8.12345, not -8.4 or the mean)
    assert t.speed_mps == -8.12345 and t.state()["speed_mps"] == -8.123


def test_an_id_goes_to_the_group_sharing_most_of_its_cars_not_to_the_larger_group_first():
    g = TrainGrouper()
    g.update([car(1, 100.0), car(2, 122.8), car(3, 145.6), car(4, 400.0)])  # trains 0 (cars 1-3) and 1 (car 4)
    # now car 1 runs with car 4 and a new car 9 (three cars, one of train 0's, one of train 1's) and cars 2 and 3
    # (two of train 0's) on their own: train 0's id goes with the two, the three keep train 1's, none is new
    trains = g.update([car(1, 100.0), car(4, 122.8), car(9, 145.6), car(2, 300.0), car(3, 322.8)])
    assert {t.cars: t.train_id for t in trains} == {(1, 4, 9): 1, (2, 3): 0}
    # a group sharing no cars with any earlier train gets a new id even when old ids are free
    (t,) = g.update([car(20, 100.0)])
    assert t.train_id == 2
    # a train seen as two that share its cars equally: the larger group keeps its id, whichever comes first
    # along the track
    for larger_first in (True, False):
        g = TrainGrouper()
        g.update([car(1, 100.0), car(2, 122.8), car(3, 145.6), car(4, 168.4)])
        three, two = (100.0, 300.0) if larger_first else (300.0, 100.0)
        trains = g.update([car(1, two), car(2, two + 22.8), car(3, three), car(4, three + 22.8), car(9, three + 45.6)])
        assert {t.cars: t.train_id for t in trains} == {(1, 2): 1, (3, 4, 9): 0}
