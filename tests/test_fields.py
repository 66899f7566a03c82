"""The field machinery itself (calib.config.fields), on small models declared here.

Every expected output is written out by hand: the JSON Schema, the commented
YAML, the flattened keys, the loader's and the constructor's messages and the
Markdown reference, so a changed word, key, symbol or indent fails a test.
"""

import dataclasses
from dataclasses import MISSING, dataclass
from decimal import Decimal

import pytest

from calib.config import fields
from calib.config.errors import ConfigErrors
from calib.config.fields import (
    Model,
    ModelInvalid,
    Spec,
    flatten,
    json_schema,
    load_model,
    markdown_reference,
    spec_field,
    to_plain,
    to_yaml,
)
from calib.config.strict_yaml import parse_yaml


@dataclass(frozen=True, kw_only=True)
class Leaf(Model):
    """A nested block: its height.

    This second line stays out of the schema and the reference.
    """

    height_m: float = spec_field("height above rail", default=1.5, unit="m", ge=0.5, le=6.0)
    note: str | None = spec_field("free text", default=None)


@dataclass(frozen=True, kw_only=True)
class Box(Model):
    """The top block: one field of each kind."""

    name: str = spec_field("box name", pattern=r"[a-z]+", pattern_help="lowercase letters")
    count: int = spec_field("how many", default=3, gt=0, lt=10)
    tilt_deg: float = spec_field("tilt", default=0.0, unit="deg", abs_lt=45.0)
    mode: str = spec_field("how it was set", default="auto", choices=("auto", "manual"))
    at: str | None = spec_field("UTC time", default=None, timestamp=True)
    enabled: bool = spec_field("switched on", default=True)
    size_px: tuple[int, ...] = spec_field("width, height", unit="px", default=(640, 480), lengths=(2, 4), gt=0)
    tags: tuple[str, ...] = spec_field("labels", min_items=1, pattern=r"[a-z]+")
    weights: tuple[float, ...] = spec_field("", default_factory=tuple)  # no help, no unit: no comment
    leaf: Leaf = spec_field("the nested block", default_factory=Leaf)
    leaves: tuple[Leaf, ...] = spec_field("more blocks", default=())


@dataclass(frozen=True, kw_only=True)
class Bare(Model):
    level: float = spec_field("level", lt=5.0)


Bare.__doc__ = None  # dataclass() writes a signature docstring; a model may still have none


@dataclass(frozen=True, kw_only=True)
class Kinds(Model):
    """One optional field of each type, for the type messages."""

    label: str | None = spec_field("a label", default=None)
    n: int | None = spec_field("a count", default=None)
    x: float | None = spec_field("a value", default=None)
    flag: bool | None = spec_field("a flag", default=None)
    xs: tuple[float, ...] | None = spec_field("values", default=None)
    leaves: tuple[Leaf, ...] | None = spec_field("blocks", default=None)


def box(**kw):
    return Box(**{"name": "box", "tags": ("a", "b"), **kw})


# ---------------------------------------------------------------- spec_field


def test_spec_field_puts_the_spec_and_the_defaults_on_the_dataclass_field():
    # declared inside the test, so the calls are made while the test runs
    @dataclass(frozen=True, kw_only=True)
    class Local(Model):
        a: float = spec_field("a height", unit="m", ge=0.0)
        b: int = spec_field("a count", default=4)
        c: tuple[float, ...] = spec_field("values", default_factory=tuple)

    fa, fb, fc = dataclasses.fields(Local)
    assert fa.metadata["spec"] == Spec(help="a height", unit="m", ge=0.0)
    assert fb.metadata["spec"] == Spec(help="a count")
    assert fa.default is MISSING and fa.default_factory is MISSING
    assert fb.default == 4 and fb.default_factory is MISSING
    assert fc.default is MISSING and fc.default_factory is tuple
    assert to_plain(Local(a=2)) == {"a": 2.0, "b": 4, "c": []}


# --------------------------------------------------------------- JSON Schema

LEAF_PROPERTIES = {
    "height_m": {"type": "number", "minimum": 0.5, "maximum": 6.0, "description": "height above rail [m]",
                 "default": 1.5},
    "note": {"type": "string", "description": "free text"},
}


def test_json_schema_of_a_nested_model_exactly():
    leaf = {"type": "object", "title": "Leaf", "additionalProperties": False, "properties": LEAF_PROPERTIES}
    expected = {
        "type": "object",
        "title": "Box",
        "description": "The top block: one field of each kind.",
        "additionalProperties": False,
        "required": ["name", "tags"],
        "properties": {
            "name": {"type": "string", "pattern": "^[a-z]+$", "description": "box name"},
            "count": {"type": "integer", "exclusiveMinimum": 0, "exclusiveMaximum": 10, "description": "how many",
                      "default": 3},
            "tilt_deg": {"type": "number", "exclusiveMinimum": -45.0, "exclusiveMaximum": 45.0,
                         "description": "tilt [deg]", "default": 0.0},
            "mode": {"type": "string", "enum": ["auto", "manual"], "description": "how it was set", "default": "auto"},
            "at": {"type": "string", "format": "date-time", "description": "UTC time"},
            "enabled": {"type": "boolean", "description": "switched on", "default": True},
            "size_px": {"type": "array", "items": {"type": "integer", "exclusiveMinimum": 0}, "minItems": 2,
                        "maxItems": 4, "description": "width, height [px]", "default": [640, 480]},
            "tags": {"type": "array", "items": {"type": "string", "pattern": "^[a-z]+$"}, "minItems": 1,
                     "description": "labels"},
            "weights": {"type": "array", "items": {"type": "number"}, "description": ""},
            # the field's help replaces the nested model's own description
            "leaf": {**leaf, "description": "the nested block"},
            "leaves": {"type": "array", "items": {**leaf, "description": "A nested block: its height."},
                       "description": "more blocks", "default": []},
        },
    }
    js = json_schema(Box)
    assert js == expected
    assert list(js["properties"]) == [f.name for f in dataclasses.fields(Box)]
    # tuple defaults are written as JSON lists, not tuples
    assert type(js["properties"]["size_px"]["default"]) is list
    assert type(js["properties"]["leaves"]["default"]) is list


def test_json_schema_without_a_docstring_or_defaults():
    assert json_schema(Bare) == {
        "type": "object",
        "title": "Bare",
        "additionalProperties": False,
        "properties": {"level": {"type": "number", "exclusiveMaximum": 5.0, "description": "level"}},
        "required": ["level"],
    }
    assert json_schema(Leaf) == {
        "type": "object",
        "title": "Leaf",
        "description": "A nested block: its height.",
        "additionalProperties": False,
        "properties": LEAF_PROPERTIES,
    }


# ------------------------------------------------------------------ writing

YAML_COMMENTED = """\
# Written by a test.
#
# Second header line.
name: "box"  # box name
count: 3  # how many
tilt_deg: 0.0  # [deg] tilt
mode: "auto"  # how it was set
at: "2026-12-13T09:30:00Z"  # UTC time
enabled: false  # switched on
size_px: [640, 480]  # [px] width, height
tags: ["a", "b"]  # labels
weights: []
leaf:  # the nested block
  height_m: 2.0  # [m] height above rail
  note: "x"  # free text
leaves:  # more blocks
  - height_m: 1.0
    note: "y"
  - height_m: 1.5
"""

YAML_PLAIN = """\
name: "box"
count: 3
tilt_deg: 0.0
mode: "auto"
enabled: true
size_px: [640, 480]
tags: ["a", "b"]
weights: [0.5, 2.0]
leaf:
  height_m: 1.5
leaves: []
"""


def test_to_yaml_comments_each_field_with_unit_and_help_nested_indented():
    b = box(at="2026-12-13T09:30:00Z", enabled=False, leaf=Leaf(height_m=2.0, note="x"),
            leaves=(Leaf(height_m=1.0, note="y"), Leaf()))
    assert to_yaml(b, header="Written by a test.\n\nSecond header line.") == YAML_COMMENTED


def test_to_yaml_without_comments():
    assert to_yaml(box(weights=(0.5, 2)), comments=False) == YAML_PLAIN


def test_written_yaml_loads_back_to_the_same_model():
    b = box(at="2026-12-13T09:30:00Z", leaves=(Leaf(height_m=1.0, note="y"),))
    back, present, lines = load_model(Box, parse_yaml(to_yaml(b), "b.yaml"), "b.yaml")
    assert back == b
    assert present == {"name", "count", "tilt_deg", "mode", "at", "enabled", "size_px", "tags", "weights", "leaf",
                       "leaf.height_m", "leaves", "leaves[0].height_m", "leaves[0].note"}
    # a block mapping's line is that of its first key
    assert (lines["name"], lines["leaf"], lines["leaf.height_m"], lines["leaves[0].note"]) == (1, 11, 11, 14)


# ------------------------------------------------------------------ flatten


def test_flatten_dotted_keys_and_indices():
    plain = {"a": 1, "b": {"c": [1, 2], "d": {"e": "x"}}, "f": [{"g": 1}, {"g": 2, "h": None}], "k": []}
    assert flatten(plain) == {"a": 1, "b.c": [1, 2], "b.d.e": "x", "f[0].g": 1, "f[1].g": 2, "f[1].h": None, "k": []}


def test_flatten_under_a_prefix():
    assert flatten({"a": {"b": 2}}, "top") == {"top.a.b": 2}
    assert flatten([{"a": 1}, {"a": 3}], "xs") == {"xs[0].a": 1, "xs[1].a": 3}
    assert flatten(7, "leaf") == {"leaf": 7}


def test_flatten_of_a_model():
    b = box(leaves=(Leaf(note="n"),))
    assert flatten(to_plain(b)) == {
        "name": "box", "count": 3, "tilt_deg": 0.0, "mode": "auto", "enabled": True, "size_px": [640, 480],
        "tags": ["a", "b"], "weights": [], "leaf.height_m": 1.5, "leaves[0].height_m": 1.5, "leaves[0].note": "n",
    }


# ----------------------------------------------------------------- messages


def _load_errors(text: str):
    with pytest.raises(ConfigErrors) as exc:
        load_model(Kinds, parse_yaml(text, "k.yaml"), "k.yaml")
    return [(e.line, e.field, e.message) for e in exc.value.errors]


def test_loader_names_the_expected_type():
    text = "label: [1, 2]\nn: {a: 1}\nx: [1]\nflag: 1\nxs: 3\nleaves: 4\n"
    assert _load_errors(text) == [
        (1, "label", "expected text, got a list"),
        (2, "n", "expected a whole number, got a mapping"),
        (3, "x", "expected a number, got a list"),
        (4, "flag", "expected true or false, got the number 1"),
        (5, "xs", "expected a list of number, got the number 3"),
        (6, "leaves", "expected a list of mapping, got the number 4"),
    ]


def test_loader_describes_the_value_it_got():
    text = "n: 1.5\nflag: 2.5\nx: true\nxs: {a: 1}\nlabel: {b: 2}\n"
    assert _load_errors(text) == [
        (5, "label", "expected text, got a mapping"),
        (1, "n", "expected a whole number, got the number 1.5"),
        (3, "x", "expected a number, got the boolean true"),
        (2, "flag", "expected true or false, got the number 2.5"),
        (4, "xs", "expected a list of number, got a mapping"),
    ]


def test_expected_falls_back_to_a_mapping():
    # the loader asks only about scalar types; any other type reads as a mapping
    assert fields._expected(Leaf) == "a mapping"
    assert fields._expected(dict) == "a mapping"
    assert fields._expected(tuple[str, ...]) == "a list of text"
    assert fields._expected(tuple[bool, ...]) == "a list of true/false"


def test_model_built_in_code_renders_strings_quoted_and_others_plain():
    with pytest.raises(ModelInvalid) as exc:
        Kinds(label=Decimal("2.5"), x="1.5", n="3", flag=0)
    assert exc.value.problems == [
        ("label", "expected text, got 2.5"),
        ("n", "expected a whole number, got '3'"),
        ("x", "expected a number, got '1.5'"),
        ("flag", "expected true or false, got 0"),
    ]
    assert str(exc.value) == ("label: expected text, got 2.5; n: expected a whole number, got '3'; "
                              "x: expected a number, got '1.5'; flag: expected true or false, got 0")


def test_model_invalid_joins_problems_and_leaves_out_an_empty_path():
    err = ModelInvalid([("", "set both or neither"), ("a.b", "must be > 0, got -1")])
    assert str(err) == "set both or neither; a.b: must be > 0, got -1"
    assert err.problems == [("", "set both or neither"), ("a.b", "must be > 0, got -1")]


def test_model_built_in_code_checks_ranges_lengths_and_patterns():
    with pytest.raises(ModelInvalid) as exc:
        Box(name="Box", count=10, tilt_deg=-45.0, mode="x", at="noon", size_px=(640,), tags=())
    assert exc.value.problems == [
        ("name", "lowercase letters, got 'Box'"),
        ("count", "must be > 0 and < 10, got 10"),
        ("tilt_deg", "must be between -45.0 and 45.0 deg (exclusive), got -45.0"),
        ("mode", "must be one of auto, manual, got 'x'"),
        ("at", "expected an ISO 8601 date-time such as 2026-12-13T09:30:00Z, got 'noon'"),
        ("size_px", "must have 2 or 4 items, got 1"),
        ("tags", "must have at least 1 item(s), got 0"),
    ]


# ---------------------------------------------------------------- reference

MD_BOX = """\
### Box file

The top block: one field of each kind.

| field | type | unit | default | allowed | meaning |
|---|---|---|---|---|---|
| `name` | text |  | **required** | lowercase letters | box name |
| `count` | whole number |  | `3` | > 0, < 10 | how many |
| `tilt_deg` | number | deg | `0.0` | \\|x\\| < 45.0 | tilt |
| `mode` | text |  | `"auto"` | auto / manual | how it was set |
| `at` | text (optional) |  | — | ISO 8601 | UTC time |
| `enabled` | true/false |  | `true` |  | switched on |
| `size_px` | list of whole number | px | `[640, 480]` | > 0, 2 or 4 items | width, height |
| `tags` | list of text |  | **required** | >= 1 items | labels |
| `weights` | list of number |  | `[]` |  |  |
| `leaf` | mapping |  | all defaults |  | the nested block |
| `leaves` | list of mapping |  | `[]` |  | more blocks |

### Box file → leaf

A nested block: its height.

| field | type | unit | default | allowed | meaning |
|---|---|---|---|---|---|
| `height_m` | number | m | `1.5` | >= 0.5, <= 6.0 | height above rail |
| `note` | text (optional) |  | — |  | free text |
"""


def test_markdown_reference_of_a_nested_model_exactly():
    assert markdown_reference(Box, "Box file") == MD_BOX


def test_markdown_reference_without_a_docstring():
    assert markdown_reference(Bare, "Bare") == (
        "### Bare\n\n\n\n"
        "| field | type | unit | default | allowed | meaning |\n"
        "|---|---|---|---|---|---|\n"
        "| `level` | number |  | **required** | < 5.0 | level |\n"
    )
