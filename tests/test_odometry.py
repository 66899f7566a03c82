"""The camera train's odometry (estimator.odometry): fixes at frame times, what is refused, what leaves no fix."""

from __future__ import annotations

import json

import numpy as np
import pytest

from calib.errors import InputError
from estimator.odometry import DRIFT_SHARE, Fix, read_odometry


def _jsonl(tmp_path, rows, name="odo.jsonl"):
    p = tmp_path / name
    p.write_text("\n".join(json.dumps(r) if isinstance(r, dict) else r for r in rows) + "\n")
    return p


def test_chainage_samples_are_interpolated_at_the_frames_time_through_the_clock_offset(tmp_path):
    p = _jsonl(tmp_path, [{"time_s": 10.0 + 0.1 * k, "chainage_m": 50.0 + 1.2 * k} for k in range(6)])
    odo = read_odometry(p, 0.0, 0.3, clock_offset_s=10.0)
    fix = odo.at(0.25)  # odometry time 10.25: a quarter of the way from sample 2 (52.4 m) to 3 (53.6 m)
    assert isinstance(fix, Fix)
    assert fix.chainage_m == pytest.approx(52.4 + 0.5 * 1.2) and fix.speed_mps == pytest.approx(12.0)
    assert fix.chainage_sigma_m == 0.3
    assert odo.at(0.5).chainage_m == pytest.approx(56.0)  # the last sample itself
    # before the first sample or after the last: no fix, and why
    assert "no sample at 9.950 s" in odo.at(-0.05) and "run from 10 to 10.5 s" in odo.at(0.6)


def test_speed_samples_integrate_from_the_start_chainage_and_their_sigma_grows_with_the_distance(tmp_path):
    p = tmp_path / "odo.csv"
    p.write_text("time_s,speed_mps\n0.0,0.0\n0.2,2.0\n0.4,4.0\n")
    odo = read_odometry(p, 100.0, 0.1)
    # trapezoids: 0.2 * 1 = 0.2 m, then 0.2 * 3 = 0.6 m
    assert odo.at(0.2).chainage_m == pytest.approx(100.2) and odo.at(0.4).chainage_m == pytest.approx(100.8)
    assert odo.at(0.4).chainage_sigma_m == pytest.approx(0.1 + DRIFT_SHARE * 0.8)
    # running down the chainage: negative speeds
    p.write_text("time_s,speed_mps\n0.0,-5.0\n0.2,-5.0\n")
    assert read_odometry(p, 100.0, 0.1).at(0.2).chainage_m == pytest.approx(99.0)


@pytest.mark.parametrize("rows, message", [
    ([], "no odometry samples"),
    ([{"time_s": 0.0}], "time_s and chainage_m or speed_mps"),
    ([{"time_s": 0.0, "chainage_m": 1.0}, {"time_s": 0.1}], "line 2: chainage_m: missing"),
    ([{"time_s": 0.0, "chainage_m": 1.0}, {"time_s": "soon", "chainage_m": 2.0}], "line 2: time_s: not a number"),
    ([{"time_s": 0.0, "chainage_m": 1.0}, {"time_s": 0.2, "chainage_m": 2.0}, {"time_s": 0.1, "chainage_m": 3.0}],
     "line 3: time_s: 0.1 s does not come after 0.2 s"),
    ([{"time_s": 0.0, "chainage_m": 1.0}, {"time_s": 0.0, "chainage_m": 1.0}], "line 2: time_s"),
    (["{\"time_s\": 0.0, \"chainage_m\": 1.0}", "not json"], "line 2: not a JSON object"),
])
def test_what_cannot_mean_anything_is_refused_naming_the_file_line_and_field(tmp_path, rows, message):
    p = _jsonl(tmp_path, rows)
    with pytest.raises(InputError, match=message) as e:
        read_odometry(p, 0.0, 0.3)
    assert str(p) in str(e.value)
    with pytest.raises(InputError, match="cannot read the odometry"):
        read_odometry(tmp_path / "missing.jsonl", 0.0, 0.3)


def test_nan_samples_impossible_speeds_and_gaps_leave_the_frames_there_without_a_fix(tmp_path):
    rows = [{"time_s": 0.1 * k, "chainage_m": 10.0 + k} for k in range(10)]
    rows[3]["chainage_m"] = None  # null: NaN
    rows[6]["chainage_m"] = 90.0  # 80 m in 0.1 s
    rows[9]["time_s"] = 2.0  # 1.2 s after the sample before
    odo = read_odometry(_jsonl(tmp_path, rows), 0.0, 0.3)
    assert isinstance(odo.at(0.15), Fix)
    assert "line 4: chainage_m or its sigma is not a finite number" in odo.at(0.25)
    assert "line 4" in odo.at(0.35)  # both intervals touching the NaN sample
    assert isinstance(odo.at(0.45), Fix)
    assert "more than 40 m/s" in odo.at(0.55) and "more than 40 m/s" in odo.at(0.65)
    assert "a gap of 1.20 s" in odo.at(1.5)
    # integrated speed: an impossible speed, and a NaN one spoils every fix after it (the integral is lost)
    p = tmp_path / "v.csv"
    p.write_text("time_s,speed_mps\n0,5\n0.1,5\n0.2,55\n0.3,5\n0.4,5\n")
    odo = read_odometry(p, 0.0, 0.1)
    assert "55.0 m/s" in odo.at(0.15) and isinstance(odo.at(0.35), Fix)
    p.write_text("time_s,speed_mps\n0,5\n0.1,5\n0.2,nan\n0.3,5\n0.4,5\n")
    odo = read_odometry(p, 0.0, 0.1)
    assert isinstance(odo.at(0.05), Fix) and all("line 4" in odo.at(t) for t in (0.15, 0.25, 0.35))
    assert np.isfinite(odo.chainage_m).all()


def test_the_messages_name_the_line_and_what_is_wrong_exactly(tmp_path):
    # the first row decides the columns: what it holds is said
    for rows, said in (([{"distance": 1.0}, {"time_s": 0.1, "chainage_m": 2.0}], "line 1: time_s and chainage_m or "
                        "speed_mps: expected, got distance"),
                       ([{}, {"time_s": 0.1, "chainage_m": 2.0}], "expected, got nothing"),
                       ([{"time_s": 0.0, "chainage_m": 1.0}, {"time_s": None, "chainage_m": 2.0}],
                        "line 2: time_s: not a finite number"),
                       ([{"time_s": 0.0, "chainage_m": 1.0}, {"time_s": 0.0, "chainage_m": 1.0}],
                        "line 2: time_s: 0 s does not come after 0 s (time runs backwards or stands)"),
                       (["[1, 2]"], ": line 1: not a JSON object")):
        p = _jsonl(tmp_path, rows)
        with pytest.raises(InputError) as e:
            read_odometry(p, 0.0, 0.3)
        assert str(e.value).startswith(f"{p}: ") and str(e.value).endswith(said)
    with pytest.raises(InputError, match="No such file or directory"):
        read_odometry(tmp_path / "missing.jsonl", 0.0, 0.3)
    csv = tmp_path / "odo.csv"
    csv.write_text("time_s,speed_mps\n0.0,1.0\n0.1,fast\n")
    with pytest.raises(InputError) as e:
        read_odometry(csv, 0.0, 0.3)
    assert str(e.value) == f"{csv}: line 3: speed_mps: not a number ('fast')"


def test_reasons_for_no_fix_name_the_file_the_line_and_the_numbers(tmp_path):
    p = _jsonl(tmp_path, [{"time_s": 0.0, "chainage_m": 0.0}, {"time_s": 0.1, "chainage_m": 1.0},
                          {"time_s": 0.2, "chainage_m": 6.0}, {"time_s": 0.3, "chainage_m": 7.0},
                          {"time_s": 1.3, "chainage_m": 17.0}, {"time_s": 1.4, "chainage_m": 18.0}])
    odo = read_odometry(p, 0.0, 0.3)
    assert len(odo.bad) == 5
    assert odo.at(0.15) == f"{p}: line 3: the chainage moves 5.0 m in 0.100 s (more than 40 m/s)"
    assert odo.at(0.8) == f"{p}: a gap of 1.00 s between samples at 0.3 and 1.3 s (more than 0.5 s)"
    # a frame at a sample's time that ends a bad interval and begins a good one reads the good one
    assert odo.at(1.3).chainage_m == pytest.approx(17.0)
    assert odo.at(0.05).chainage_m == pytest.approx(0.5) and odo.at(0.0).chainage_m == 0.0  # the first sample too
    # a wider gap allowed: the frames in it are read
    assert read_odometry(p, 0.0, 0.3, max_gap_s=2.0).at(0.8).chainage_m == pytest.approx(12.0)
    fast = tmp_path / "fast.csv"
    fast.write_text("time_s,speed_mps\n0.0,10.0\n0.1,10.0\n0.2,45.0\n0.3,10.0\n")
    odo = read_odometry(fast, 0.0, 0.3)
    assert odo.at(0.05).chainage_m == pytest.approx(0.5)
    assert odo.at(0.15) == f"{fast}: line 4: a speed of 45.0 m/s (more than 40)"
    assert len(odo.bad) == 3


def test_limits_are_inclusive_and_a_sample_may_carry_its_own_sigma(tmp_path):
    # exactly 40 m/s, a gap of exactly 0.5 s: still read
    p = _jsonl(tmp_path, [{"time_s": 0.0, "chainage_m": 0.0}, {"time_s": 0.5, "chainage_m": 20.0},
                          {"time_s": 1.0, "chainage_m": 25.0, "chainage_sigma_m": 0.0},
                          {"time_s": 1.25, "chainage_m": 26.0, "chainage_sigma_m": 0.0}])
    odo = read_odometry(p, 0.0, 0.3)
    assert odo.at(0.25).chainage_m == pytest.approx(10.0) and odo.at(0.25).speed_mps == pytest.approx(40.0)
    # the samples' own sigmas (0 is a sigma): the larger of the two around the frame
    assert odo.at(0.75).chainage_sigma_m == 0.3 and odo.at(1.1).chainage_sigma_m == 0.0
    speed = tmp_path / "speed.csv"
    speed.write_text("time_s,speed_mps\n0.0,40.0\n0.1,40.0\n")
    assert read_odometry(speed, 5.0, 0.1).at(0.05).chainage_m == pytest.approx(7.0)
    # integrated speed starts at the start chainage with the start sigma, the first sample included
    assert read_odometry(speed, 5.0, 0.1).at(0.0).chainage_m == 5.0
    assert read_odometry(speed, 5.0, 0.1).sigma_m[0] == 0.1
    # an empty CSV cell is a value not given (the run's sigma), a blank JSON line is skipped
    cells = tmp_path / "cells.csv"
    cells.write_text("time_s,chainage_m,chainage_sigma_m\n0.0,1.0,\n0.1,2.0,0.05\n")
    assert read_odometry(cells, 0.0, 0.3).at(0.0).chainage_sigma_m == 0.3
    blank = _jsonl(tmp_path, [{"time_s": 0.0, "chainage_m": 1.0}, "", {"time_s": 0.1, "chainage_m": 2.0}])
    assert read_odometry(blank, 0.0, 0.3).at(0.1).chainage_m == pytest.approx(2.0)


def test_one_sample_is_a_fix_at_its_own_time_only(tmp_path):
    p = _jsonl(tmp_path, [{"time_s": 2.0, "chainage_m": 40.0, "chainage_sigma_m": 0.2}])
    odo = read_odometry(p, 0.0, 0.3)
    assert odo.at(2.0) == Fix(40.0, 0.2, 0.0)
    assert isinstance(odo.at(2.1), str)


def test_parsed_rows_read_on_the_odometrys_own_clock_and_a_bad_speed_spoils_the_rest(tmp_path):
    from estimator.odometry import parse_odometry

    rows = [{"line": k + 1, "time_s": 0.1 * k, "speed_mps": 5.0} for k in range(5)]
    fix = parse_odometry(rows, "src", 0.0, 0.3).at(0.0)  # no clock offset unless given
    assert isinstance(fix, Fix) and fix.chainage_m == 0.0 and fix.speed_mps == 5.0
    rows[2]["speed_mps"] = float("nan")
    odo = parse_odometry(rows, "src", 0.0, 0.3)
    assert len(odo.bad) == 4 and odo.bad[0] is None and all(b is not None for b in odo.bad[1:])
    assert odo.at(0.35) == "src: line 3: speed_mps or its sigma is not a finite number"
    with pytest.raises(InputError) as e:
        parse_odometry([{"line": 1, "distance": 1.0, "speed": 2.0}], "src", 0.0, 0.3)
    assert str(e.value).endswith("expected, got distance, speed")
    with pytest.raises(InputError) as e:
        read_odometry(tmp_path / "missing.jsonl", 0.0, 0.3)
    assert str(e.value) == f"{tmp_path / 'missing.jsonl'}: cannot read the odometry (No such file or directory)"
