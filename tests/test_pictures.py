"""Pictures of a run (estimator.pictures): what is drawn (track series, zone spans) and that the files are written."""

from __future__ import annotations

import numpy as np
import pytest

from estimator.pictures import track_series, write_run_pictures, zone_spans


def _track(tid, r, confirmed=True):
    return {"id": tid, "range_m": r, "range_sigma_m": 0.1 * r, "lateral_m": 1.5, "lateral_sigma_m": 0.05,
            "confirmed": confirmed}


RECORDS = [
    {"frame": 0, "time_s": 0.0, "tracks": [_track(3, 50.0, False)], "zones": [{"zone": "Z", "state": "unknown"}]},
    {"frame": 1, "time_s": 0.5, "tracks": [_track(3, 48.0), _track(4, 80.0, False)],
     "zones": [{"zone": "Z", "state": "occupied"}]},
    {"frame": 2, "time_s": 1.0, "tracks": [_track(4, 79.0)], "zones": [{"zone": "Z", "state": "occupied"}]},
    {"frame": 3, "time_s": 1.5, "tracks": [], "zones": [{"zone": "Z", "state": "clear"}]},
]


def test_each_tracks_series_holds_the_frames_it_lived_in():
    s = track_series(RECORDS)
    assert sorted(s) == [3, 4]
    assert s[3]["t"].tolist() == [0.0, 0.5] and s[3]["range_m"].tolist() == [50.0, 48.0]
    assert s[3]["confirmed"].tolist() == [False, True] and s[4]["t"].tolist() == [0.5, 1.0]
    assert s[4]["range_sigma_m"].tolist() == pytest.approx([8.0, 7.9])


def test_a_zones_spans_run_from_each_change_to_the_next_and_the_last_one_frame_past_the_end():
    assert zone_spans(RECORDS) == {"Z": [(0.0, 0.5, "unknown"), (0.5, 1.5, "occupied"), (1.5, 2.0, "clear")]}
    # untimed records are placed at their frame numbers
    untimed = [{**r, "time_s": None} for r in RECORDS]
    assert zone_spans(untimed)["Z"][1] == (1.0, 3.0, "occupied")


def test_the_pictures_are_written_as_pngs_only_for_what_the_run_has(tmp_path):
    paths = write_run_pictures(RECORDS, tmp_path / "p")
    assert [p.name for p in paths] == ["tracks.png", "zones.png"]
    assert all(p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" for p in paths)
    assert write_run_pictures([{"frame": 0, "time_s": 0.0, "tracks": []}], tmp_path / "q") == []
    # a track record without a range (a run before ranges were recorded) is drawn without one
    bare = {k: v for k, v in _track(1, 9.0).items() if not k.startswith("range")}
    assert np.isnan(track_series([{"frame": 0, "time_s": 0.0, "tracks": [bare]}])[1]["range_m"][0])
