"""The results record: one JSON object per frame of ``estimate run`` (docs/estimator.md, "Output").

The one place the record's format is defined: ``FRAME_RECORD`` is its JSON Schema (draft
2020-12; ``estimate schema`` prints it), and ``problems`` checks a record against it. Later
stages add their fields here. The test suite runs every record it makes through ``problems``
(``estimator.runner`` checks each record it writes when ``VALIDATE_ENV`` is set, as the
tests' conftest sets it).

``problems`` reads the subset of JSON Schema this module writes: ``type`` (one or a list),
``required``, ``properties``, ``additionalProperties: false``, ``items``, ``prefixItems``,
``minItems``, ``maxItems``, ``enum``, ``minimum``, ``exclusiveMinimum``, ``maximum`` and
``$ref`` into ``$defs``. (No library: the format is small, and the product has no other use for one.)
"""

from __future__ import annotations

import math

__all__ = ["FRAME_RECORD", "TIMING_FIELDS", "VALIDATE_ENV", "problems", "without_timings", "zone_timeline"]

VALIDATE_ENV = "ESTIMATOR_VALIDATE_RECORDS"

_NUM = {"type": "number"}
_NONNEG = {"type": "number", "minimum": 0}
_POS = {"type": "number", "exclusiveMinimum": 0}
_INT0 = {"type": "integer", "minimum": 0}
#: the mark of a field that measures time: two runs of the same frames differ in it, and only in such fields
_TIMING = {"$comment": "timing"}
_POLYGON = {"type": "array", "minItems": 3, "items": {"type": "array", "prefixItems": [_NUM, _NUM], "minItems": 2,
                                                        "maxItems": 2}}
_COUNT = {"type": "object", "additionalProperties": False, "required": ["candidates", "examined"],
          "properties": {"candidates": _INT0, "examined": _INT0}}


def _obj(required: dict, optional: dict | None = None) -> dict:
    props = {**required, **(optional or {})}
    return {"type": "object", "additionalProperties": False, "required": list(required), "properties": props}


_SAMPLE = _obj({"u": _NUM, "v_top": _NUM, "v_bottom": _NUM, "range_m": _POS, "x_m": _NUM, "z_m": _NUM},
               {"range_sigma_m": _NONNEG})
_DETECTION = _obj(
    {"id": _INT0, "score": _NONNEG, "polygon": _POLYGON, "stock": {"type": "string"}, "window_height_m": _POS,
     "range_m": _POS, "samples": {"type": "array", "minItems": 1, "items": {"$ref": "#/$defs/sample"}}},
    {"range_sigma_m": _NONNEG,
     "side_line": _obj({"x_m": _NUM, "z_m": _NUM, "heading_deg": {"type": "number", "minimum": -90, "maximum": 90}}),
     "windows": _obj({"runs": _INT0}, {"width_m": _NONNEG, "pitch_m": _NONNEG, "count": _INT0, "length_m": _NONNEG}),
     "out_of_view": {"type": "array", "maxItems": 2, "items": {"enum": ["left", "right"]}},
     "stock_confidence": {"type": "number", "minimum": 0, "maximum": 1},
     "observation": _obj({"line_track": {"type": "string"}, "chainage_m": _NUM, "chainage_sigma_m": _NONNEG,
                          "whole": {"type": "boolean"}, "anchored": {"type": "boolean"}},
                         {"chainage_shared_sigma_m": _NONNEG}),
     "candidates": {"type": "array", "items": _obj({"stock": {"type": "string"}, "range_m": _POS,
                                                    "score": {"type": "number", "minimum": 0, "maximum": 1}},
                                                   {"range_sigma_m": _NONNEG})}})
_UNRANGED = _obj({"id": _INT0, "score": _NONNEG, "polygon": _POLYGON, "reason": {"type": "string"}})
_REJECTED = _obj({"id": _INT0, "score": _NONNEG, "polygon": _POLYGON, "range_m": _NUM,
                  "check": {"enum": ["range", "lateral", "height", "length", "windows"]}, "reason": {"type": "string"}})
_TRACK = _obj({"id": _INT0, "line_track": {"type": "string"}, "confirmed": {"type": "boolean"},
               "detection": {"type": ["integer", "null"], "minimum": 0}, "chainage_m": _NUM,
               "chainage_sigma_m": _NONNEG, "speed_mps": _NUM, "speed_sigma_mps": _NONNEG, "lateral_m": _NUM,
               "lateral_sigma_m": _NONNEG, "last_seen_s": _NUM, "stock": {"type": ["string", "null"]},
               "stock_scores": {"type": "object"}, "line_track_probabilities": {"type": "object"}},
              {"range_m": _POS, "range_sigma_m": _NONNEG, "train": {"type": ["integer", "null"], "minimum": 0}})
_TRAIN = _obj({"id": _INT0, "line_track": {"type": "string"}, "cars": {"type": "array", "minItems": 1, "items": _INT0},
               "centres_m": {"type": "array", "minItems": 1, "items": _NUM}, "speed_mps": _NUM})
_ZONE = _obj({"zone": {"type": "string"}, "state": {"enum": ["occupied", "clear", "unknown"]},
              "reason": {"type": ["string", "null"]}},
             {"probability": {"type": "number", "minimum": 0, "maximum": 1}, "track": _INT0, "lost_track": _INT0,
              "train": _INT0,
              "line_track": {"type": "string"}, "distance_m": _NONNEG, "distance_sigma_m": _NONNEG,
              "closing_speed_mps": _NUM, "time_to_zone_s": {"type": ["number", "null"], "minimum": 0}})
_CONDITIONS = _obj({"light": {"enum": ["dark", "bright"]}, "median_level": _NONNEG,
                    "saturated_share": {"type": "number", "minimum": 0, "maximum": 1}, "glare": {"type": "boolean"}})

#: The JSON Schema of one frame record.
FRAME_RECORD: dict = {
    "$schema": "https://json-schema.org/draft/2020-12/schema",
    "title": "estimate run: one frame's results",
    **_obj({"frame": _INT0, "source": {"type": "string"}, "time_s": {"type": ["number", "null"]},
            "process_ms": {**_NONNEG, **_TIMING},
            "detections": {"type": "array", "items": {"$ref": "#/$defs/detection"}},
            "unranged": {"type": "array", "items": {"$ref": "#/$defs/unranged"}},
            "rejected": {"type": "array", "items": {"$ref": "#/$defs/rejected"}},
            "warnings": {"type": "array", "items": {"type": "string"}}},
           {"seq": _INT0, "age_s": {**_NONNEG, **_TIMING}, "heartbeat": {"enum": [True]},
            "line": _obj({"line_id": {"type": "string"}, "sha256": {"type": "string"}}),
            "capped": _COUNT, "budget": _COUNT, "dropped_before": {"type": "integer", "minimum": 1},
            "tracks": {"type": "array", "items": {"$ref": "#/$defs/track"}},
            "trains": {"type": "array", "items": {"$ref": "#/$defs/train"}},
            "zones": {"type": "array", "items": {"$ref": "#/$defs/zone"}}, "conditions": _CONDITIONS,
            "lean_check": _obj({"seen_deg": _NUM, "expected_deg": _NUM}),
            "camera": _obj({"x_m": _NUM, "y_m": _NUM, "heading_deg": _NUM, "along_sigma_m": _NONNEG})}),
    "$defs": {"sample": _SAMPLE, "detection": _DETECTION, "unranged": _UNRANGED, "rejected": _REJECTED,
              "track": _TRACK, "train": _TRAIN, "zone": _ZONE},
}

#: The record's fields the schema marks as timings (``"$comment": "timing"``)
TIMING_FIELDS = frozenset(k for k, v in FRAME_RECORD["properties"].items() if v.get("$comment") == "timing")


def without_timings(record: dict) -> dict:
    """``record`` less its ``TIMING_FIELDS``: what two runs over the same frames agree on (a file run's, resumed
    or not, in one process or several, on Ray or not)."""
    return {k: v for k, v in record.items() if k not in TIMING_FIELDS}


_TYPES = {"object": dict, "array": list, "string": str, "boolean": bool, "null": type(None)}


def _is(value, t: str) -> bool:
    if t == "integer":
        return isinstance(value, int) and not isinstance(value, bool)
    if t == "number":
        return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
    return isinstance(value, _TYPES[t])


def problems(record, schema: dict = FRAME_RECORD) -> list[str]:
    """Where ``record`` departs from ``schema`` (``FRAME_RECORD`` by default): a list of
    ``"path: what"`` lines, empty when it conforms."""
    out: list[str] = []
    _check(record, schema, "$", schema, out)
    return out


def _check(v, s: dict, path: str, root: dict, out: list) -> None:
    if "$ref" in s:
        s = root["$defs"][s["$ref"].rsplit("/", 1)[-1]]
    if "enum" in s and v not in s["enum"]:
        out.append(f"{path}: {v!r} is not one of {s['enum']}")
        return
    types = s.get("type")
    if types is not None:
        types = [types] if isinstance(types, str) else types
        if not any(_is(v, t) for t in types):
            out.append(f"{path}: expected {' or '.join(types)}, got {type(v).__name__} {v!r:.40}")
            return
    if isinstance(v, (int, float)) and not isinstance(v, bool):
        if "minimum" in s and v < s["minimum"]:
            out.append(f"{path}: {v} is below {s['minimum']}")
        if "exclusiveMinimum" in s and v <= s["exclusiveMinimum"]:
            out.append(f"{path}: {v} is not above {s['exclusiveMinimum']}")
        if "maximum" in s and v > s["maximum"]:
            out.append(f"{path}: {v} is above {s['maximum']}")
    if isinstance(v, dict):
        for key in s.get("required", ()):
            if key not in v:
                out.append(f"{path}: '{key}' is missing")
        props = s.get("properties", {})
        for key, sub in v.items():
            if key in props:
                _check(sub, props[key], f"{path}.{key}", root, out)
            elif s.get("additionalProperties") is False:
                out.append(f"{path}: '{key}' is not a field of this object")
    if isinstance(v, list):
        if len(v) < s.get("minItems", 0):
            out.append(f"{path}: {len(v)} items, at least {s['minItems']} expected")
        if "maxItems" in s and len(v) > s["maxItems"]:
            out.append(f"{path}: {len(v)} items, at most {s['maxItems']} expected")
        prefix = s.get("prefixItems", [])
        for i, item in enumerate(v):
            sub = prefix[i] if i < len(prefix) else s.get("items")
            if sub is not None:
                _check(item, sub, f"{path}[{i}]", root, out)


def zone_timeline(records: list[dict]) -> dict[str, list[dict]]:
    """Each zone's decision sequence over a run's records: its changes, ``{"frame", "time_s", "state", "reason",
    "frames"}`` (``frames``: how many frames the state then held), in the order of the run. Records without
    ``zones`` (a run without a line) give none."""
    out: dict[str, list[dict]] = {}
    for rec in records:
        for z in rec.get("zones") or ():
            seq = out.setdefault(z["zone"], [])
            if seq and seq[-1]["state"] == z["state"]:
                seq[-1]["frames"] += 1
                continue
            seq.append({"frame": rec.get("frame"), "time_s": rec.get("time_s"), "state": z["state"],
                        "reason": z.get("reason"), "track": z.get("track", z.get("lost_track")), "frames": 1})
    return out
