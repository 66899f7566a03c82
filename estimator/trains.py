"""Trains: the carriage tracks grouped into trains, frame by frame, with ids kept (pure: numpy; issue 18, item 3).

Stage: tracks -> **trains** (-> zone decisions). The cars of one train are coupled: they run
on one line track, their sides on one side line, at one speed, one behind the other. Each
frame the confirmed car tracks are grouped by that: two cars are of one train when they are
on the same line track, their sides within ``TRAIN_LATERAL_M`` of each other, their centres
within ``LINK_M`` (two cars' pitch and a margin: a car between them may be unseen) and their
speeds within ``SPEED_TOL_MPS`` and twice their combined sigma; a train is a chain of such
pairs, no longer than ``TRAIN_SPAN_M``. Tentative tracks belong to no train (they are not yet
known to be cars).

A train keeps its id from frame to frame: the pairs of a group and a train of the frame before
that share cars are taken greedily, the pair sharing most cars first (then the larger group,
then the older id), each group and each id in one pair at most; a group left without an id (a
train seen as one that turns out to be two, or cars of no earlier train) gets a new one. An id
is never used twice.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from estimator.tracking import TRAIN_SPAN_M, CarTrack, on_one_side_line

__all__ = ["LINK_M", "SPEED_TOL_MPS", "Train", "TrainGrouper", "group_cars"]

LINK_M = 60.0  # two cars' centres this near may be neighbours in a train (a 26 m car's pitch twice, and a margin)
SPEED_TOL_MPS = 1.0  # coupled cars' speeds: their estimates this alike (and within twice their sigmas)


@dataclass(frozen=True)
class Train:
    """One train this frame: its cars' track ids (by increasing chainage), where they are, how fast it runs."""

    train_id: int
    line_track: str
    cars: tuple[int, ...]
    centres_m: tuple[float, ...]
    speed_mps: float

    def state(self) -> dict:
        """The JSON-ready state (``trains`` of a frame record)."""
        return {"id": self.train_id, "line_track": self.line_track, "cars": list(self.cars),
                "centres_m": [round(c, 3) for c in self.centres_m], "speed_mps": round(self.speed_mps, 3)}


def _coupled(a: CarTrack, b: CarTrack) -> bool:
    speed_sigma = math.sqrt(float(a.P[1, 1]) + float(b.P[1, 1]))
    return (on_one_side_line(a.line_track, a.lateral_m, b.line_track, b.lateral_m)
            and abs(float(a.x[0]) - float(b.x[0])) <= LINK_M
            and abs(float(a.x[1]) - float(b.x[1])) <= SPEED_TOL_MPS + 2.0 * speed_sigma)


def group_cars(tracks) -> list[list[CarTrack]]:
    """The confirmed tracks in groups of one train each (``_coupled`` pairs chained, each group by increasing
    chainage, no longer than ``TRAIN_SPAN_M``: a chain that would be is cut where its gap is widest)."""
    cars = sorted((t for t in tracks if t.confirmed), key=lambda t: (t.line_track, float(t.x[0]), t.track_id))
    parent = list(range(len(cars)))

    def root(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    for i in range(len(cars)):
        for j in range(i + 1, len(cars)):
            if _coupled(cars[i], cars[j]):
                parent[root(j)] = root(i)
    groups: dict[int, list[CarTrack]] = {}
    for i, t in enumerate(cars):
        groups.setdefault(root(i), []).append(t)
    out = []
    for g in groups.values():
        out += _cut(g)
    return out


def _cut(group: list[CarTrack]) -> list[list[CarTrack]]:
    """A chain of cars split at its widest gaps until each part spans ``TRAIN_SPAN_M`` at most."""
    if float(group[-1].x[0]) - float(group[0].x[0]) <= TRAIN_SPAN_M:
        return [group]
    gaps = [float(b.x[0]) - float(a.x[0]) for a, b in zip(group, group[1:])]
    k = max(range(len(gaps)), key=gaps.__getitem__) + 1
    return _cut(group[:k]) + _cut(group[k:])


class TrainGrouper:
    """Trains across frames: ``update`` groups each frame's confirmed tracks (``group_cars``) and keeps ids."""

    def __init__(self) -> None:
        self._members: dict[int, set[int]] = {}  # the frame before's trains: id -> its cars' track ids
        self._next_id = 0

    def update(self, tracks) -> list[Train]:
        """This frame's trains; each car track's ``train_id`` set (None for a track in no train)."""
        for t in tracks:
            t.train_id = None
        groups = group_cars(tracks)
        members = [{t.track_id for t in g} for g in groups]
        # each (group, earlier train) pair sharing cars, the most shared first, then the larger group, the older id
        pairs = sorted(((len(ids & m), len(ids), -tid, k, tid) for k, ids in enumerate(members)
                        for tid, m in self._members.items() if ids & m), reverse=True)
        train_id_of_group: dict[int, int] = {}
        for *_, k, tid in pairs:
            if k not in train_id_of_group and tid not in train_id_of_group.values():
                train_id_of_group[k] = tid
        trains = []
        for k, g in enumerate(groups):
            if k not in train_id_of_group:
                train_id_of_group[k] = self._next_id
                self._next_id += 1
            train_id = train_id_of_group[k]
            for t in g:
                t.train_id = train_id
            speeds = sorted(float(t.x[1]) for t in g)
            trains.append(Train(train_id, g[0].line_track, tuple(t.track_id for t in g),
                                tuple(float(t.x[0]) for t in g), speeds[len(speeds) // 2]))
        self._members = {tr.train_id: set(tr.cars) for tr in trains}
        return sorted(trains, key=lambda tr: tr.train_id)
