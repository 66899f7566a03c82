"""The results record's schema (estimator.records): what estimate run writes conforms, and departures are named."""

from __future__ import annotations

import copy
import json

import pytest

from conftest import run_cli
from estimator.cli import app
from estimator.records import FRAME_RECORD, VALIDATE_ENV, problems

DET = {"id": 0, "score": 0.9, "polygon": [[1.0, 2.0], [3.0, 2.0], [3.0, 4.0]], "stock": "s", "window_height_m": 0.793,
       "range_m": 31.5, "range_sigma_m": 0.04, "side_line": {"x_m": 2.45, "z_m": 0.0, "heading_deg": 0.0},
       "samples": [{"u": 1.0, "v_top": 2.0, "v_bottom": 4.0, "range_m": 31.5, "range_sigma_m": 0.04, "x_m": 2.4,
                    "z_m": 31.4}], "windows": {"runs": 9, "count": 9}}
RECORD = {"frame": 0, "source": "f.jpg", "time_s": None, "process_ms": 20.0, "detections": [DET], "unranged": [],
          "rejected": [{"id": 1, "score": 0.5, "polygon": [[0, 0], [1, 0], [1, 1]], "range_m": 9.0, "check": "height",
                        "reason": "r"}], "warnings": []}


def test_a_record_as_documented_conforms():
    assert problems(RECORD) == []
    assert json.loads(json.dumps(FRAME_RECORD))["$defs"]["detection"]["required"][0] == "id"


@pytest.mark.parametrize("change, where", [
    (lambda r: r.pop("warnings"), "'warnings' is missing"),
    (lambda r: r.update(extra=1), "'extra' is not a field"),
    (lambda r: r["detections"][0].update(range_m=-1.0), "$.detections[0].range_m: -1.0 is not above 0"),
    (lambda r: r["detections"][0]["samples"][0].update(x_m="2"), "$.detections[0].samples[0].x_m: expected number"),
    (lambda r: r["detections"][0]["samples"][0].update(z_m=float("nan")), "samples[0].z_m: expected number"),
    (lambda r: r["rejected"][0].update(check="colour"), "is not one of"),
    (lambda r: r["detections"][0].update(polygon=[[1, 2]]), "1 items, at least 3"),
    (lambda r: r["detections"][0]["side_line"].update(heading_deg=91.0), "above 90"),
    (lambda r: r.update(frame=True), "$.frame: expected integer"),
    (lambda r: r.update(time_s="0"), "$.time_s: expected number or null"),
])
def test_a_departure_is_named_with_its_path(change, where):
    r = copy.deepcopy(RECORD)
    change(r)
    found = problems(r)
    assert any(where in p for p in found), found


def test_the_suite_checks_every_record_estimate_run_writes():
    import os

    assert os.environ.get(VALIDATE_ENV) == "1"


def test_estimate_schema_prints_the_schema():
    r = run_cli(app, "estimate", ["schema", "--json"])
    assert r.exit_code == 0 and json.loads(r.stdout) == FRAME_RECORD


def test_a_record_that_departs_stops_the_run_under_the_suite(tmp_path, monkeypatch):
    import numpy as np

    from estimator import pipeline
    from sim.dataset import write_scene
    from sim.rig import default_rig
    from sim.scene import TrainGeometry

    scene = tmp_path / "s"
    write_scene(scene, default_rig(8.0), TrainGeometry(window_height_m=0.793), "single-car", 1,
                np.random.default_rng(3), fmt="jpg")
    real = pipeline.FrameResult.record
    monkeypatch.setattr(pipeline.FrameResult, "record", lambda self, **f: {**real(self, **f), "colour": "red"})
    from calib.config.files import load_train
    from conftest import SHIPPED_FLEET

    train = SHIPPED_FLEET / "trains" / "TWL-EXAMPLE-A.yaml"
    assert load_train(train).model.camera is not None
    with pytest.raises(AssertionError, match="'colour' is not a field"):
        run_cli(app, "estimate", ["run", str(scene), "--train-config", str(train), "--out", str(tmp_path / "r.jsonl"),
                                  "--workers", "1"])


def test_the_checker_reads_each_rule_at_its_boundary():
    s = {"type": "object", "additionalProperties": False, "required": ["a"],
         "properties": {"a": {"type": "number", "minimum": 0, "maximum": 1}, "b": {"type": "number", "exclusiveMinimum": 0},
                        "c": {"type": "array", "minItems": 1, "maxItems": 2, "prefixItems": [{"type": "integer"}],
                              "items": {"type": "string"}},
                        "d": {"$ref": "#/$defs/d"}, "e": {"enum": [1, "x"]}, "f": {"type": ["boolean", "null"]}},
         "$defs": {"d": {"type": "string"}}}
    assert problems({"a": 0, "b": 1e-9, "c": [3], "d": "x", "e": "x", "f": None}, s) == []
    assert problems({"a": 1, "c": [3, "y"], "f": True}, s) == []
    assert problems({"a": -1e-9}, s) == ["$.a: -1e-09 is below 0"]
    assert problems({"a": 1.5}, s) == ["$.a: 1.5 is above 1"]
    assert problems({"a": 0, "b": 0}, s) == ["$.b: 0 is not above 0"]
    assert problems({"a": 0, "c": []}, s) == ["$.c: 0 items, at least 1 expected"]
    assert problems({"a": 0, "c": [1, "y", "z"]}, s) == ["$.c: 3 items, at most 2 expected"]
    assert problems({"a": 0, "c": ["y"]}, s) == ["$.c[0]: expected integer, got str 'y'"]
    assert problems({"a": 0, "c": [1, 2]}, s) == ["$.c[1]: expected string, got int 2"]
    assert problems({"a": 0, "d": 5}, s) == ["$.d: expected string, got int 5"]
    assert problems({"a": 0, "e": 2}, s) == ["$.e: 2 is not one of [1, 'x']"]
    assert problems({"a": 0, "f": 0}, s) == ["$.f: expected boolean or null, got int 0"]
    assert problems({"a": True}, s) == ["$.a: expected number, got bool True"]
    assert problems({"z": 1}, s) == ["$: 'a' is missing", "$: 'z' is not a field of this object"]
    assert problems([], s) == ["$: expected object, got list []"]
    # without a type, numbers still meet their bounds; without additionalProperties, other keys pass
    assert problems(5, {"minimum": 6}) == ["$: 5 is below 6"]
    assert problems({"z": 1}, {"type": "object"}) == []


def test_every_object_of_the_record_refuses_fields_it_does_not_define():
    for name, sub in FRAME_RECORD["$defs"].items():
        assert sub["additionalProperties"] is False and set(sub["required"]) <= set(sub["properties"]), name
    assert FRAME_RECORD["additionalProperties"] is False
    assert set(FRAME_RECORD["required"]) == {"frame", "source", "time_s", "process_ms", "detections", "unranged",
                                             "rejected", "warnings"}


def test_a_runs_zone_timeline_is_each_zones_changes_and_how_long_each_state_held():
    from estimator.records import zone_timeline

    def rec(k, *states):
        return {"frame": k, "time_s": k / 10, "zones": [{"zone": z, "state": st, "reason": r, **extra}
                                                         for z, st, r, extra in states]}
    recs = [rec(0, ("A", "unknown", "why", {}), ("B", "clear", None, {})),
            rec(1, ("A", "unknown", "other", {}), ("B", "clear", None, {})),
            rec(2, ("A", "occupied", None, {"track": 4}), ("B", "occupied", "lost", {"lost_track": 2})),
            {"frame": 3, "time_s": 0.3, "detections": []},  # a record without zones counts for none
            rec(4, ("A", "clear", None, {}), ("B", "occupied", None, {"track": 2}))]
    t = zone_timeline(recs)
    assert t["A"] == [{"frame": 0, "time_s": 0.0, "state": "unknown", "reason": "why", "track": None, "frames": 2},
                      {"frame": 2, "time_s": 0.2, "state": "occupied", "reason": None, "track": 4, "frames": 1},
                      {"frame": 4, "time_s": 0.4, "state": "clear", "reason": None, "track": None, "frames": 1}]
    assert [(c["state"], c["frames"], c["track"]) for c in t["B"]] == [("clear", 2, None), ("occupied", 2, 2)]
    assert zone_timeline([{"frame": 0, "detections": []}]) == {}


def test_an_object_schema_is_typed_closed_and_requires_its_fields():
    from estimator.records import _obj, problems

    s = _obj({"a": {"type": "number"}}, {"b": {"type": "string"}})
    assert s == {"type": "object", "additionalProperties": False, "required": ["a"],
                 "properties": {"a": {"type": "number"}, "b": {"type": "string"}}}
    assert problems(5, s) == ["$: expected object, got int 5"]


def test_a_nullable_field_with_a_minimum_takes_null():
    from estimator.records import problems

    s = {"type": "object", "properties": {"d": {"type": ["integer", "null"], "minimum": 0}}}
    assert problems({"d": None}, s) == [] and problems({"d": -1}, s) == ["$.d: -1 is below 0"]


def test_the_schema_marks_the_timings_and_without_timings_leaves_out_those_alone():
    from estimator.records import TIMING_FIELDS, without_timings

    # the two fields the runner fills from clocks (perf_counter), and nothing else
    assert TIMING_FIELDS == {"process_ms", "age_s"}
    rec = {"frame": 3, "seq": 3, "source": "a.jpg", "time_s": 0.12, "process_ms": 41.0, "age_s": 0.2,
           "detections": [], "unranged": [], "rejected": [], "warnings": []}
    assert without_timings(rec) == {k: v for k, v in rec.items() if k not in ("process_ms", "age_s")}
    assert "process_ms" in rec  # the record itself untouched
