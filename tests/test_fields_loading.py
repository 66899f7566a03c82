"""The strict loader's error paths and the checks on models built in code (calib.config.fields).

Small models declared here, YAML text written here, and every expected
(line, field, message) written out by hand, so that a changed word, line,
path, bound or conversion fails a test (issue 16: mutants that survived).
"""

from dataclasses import MISSING, dataclass
from decimal import Decimal

import pytest

from calib.config import fields
from calib.config.errors import ConfigErrors
from calib.config.fields import Model, ModelInvalid, load_model, spec_field, to_yaml
from calib.config.strict_yaml import parse_yaml


@dataclass(frozen=True, kw_only=True)
class Inner(Model):
    """An inner block."""

    depth_m: float = spec_field("depth", default=1.0, unit="m", ge=0.0)


@dataclass(frozen=True, kw_only=True)
class Outer(Model):
    """The top block."""

    alpha_m: float = spec_field("first alpha", gt=0.0)
    alpha_s: float = spec_field("second alpha")
    label: str | None = spec_field("a label", default=None)
    code: str = spec_field("a code", default="ab", pattern=r"[a-z]+")  # no pattern_help
    xs: tuple[int, ...] = spec_field("counts", default=(), lt=10)
    ws: tuple[float, ...] = spec_field("weights", default=())
    inner: Inner = spec_field("the inner block", default_factory=Inner)
    inners: tuple[Inner, ...] = spec_field("more inner blocks", default=())


@dataclass(frozen=True, kw_only=True)
class Checked(Model):
    """A model whose cross-field rule names paths the file may not have."""

    n: int = spec_field("a count", default=0)
    m: int | None = spec_field("another count", default=None)
    xs: tuple[int, ...] = spec_field("counts", default=())

    def check(self):
        if self.n > 1:
            yield "xs[9]", "no such item"
            yield "m", "m must be set when n > 1"


@dataclass(frozen=True, kw_only=True)
class Bounds(Model):
    ge: float | None = spec_field("", default=None, ge=1.0)
    gt: float | None = spec_field("", default=None, gt=1.0)
    le: float | None = spec_field("", default=None, le=1.0, unit="m")
    lt: float | None = spec_field("", default=None, lt=1.0)
    band: float | None = spec_field("", default=None, ge=0.0, lt=1.0)


@dataclass(frozen=True, kw_only=True)
class Refuses(Model):
    """A model that refuses itself without naming a problem."""

    n: int = spec_field("a count", default=0)

    def __post_init__(self) -> None:
        raise ModelInvalid([])


def _errors(cls, text: str, file: str = "o.yaml"):
    with pytest.raises(ConfigErrors) as exc:
        load_model(cls, parse_yaml(text, file), file)
    return [(e.line, e.field, e.message) for e in exc.value.errors]


def _problems(cls, **kw):
    with pytest.raises(ModelInvalid) as exc:
        cls(**kw)
    return exc.value.problems


# ------------------------------------------------------------ _load_model


def test_an_empty_file_is_one_error_naming_the_file_only():
    for node in (None, parse_yaml("# only a comment\n", "e.yaml")):
        with pytest.raises(ConfigErrors) as exc:
            load_model(Outer, node, "e.yaml")
        assert [e.as_dict() for e in exc.value.errors] == [
            {"file": "e.yaml", "line": None, "field": None, "message": "file is empty"}]
        assert str(exc.value) == "e.yaml: file is empty"


def test_a_model_refused_without_a_problem_is_reported_as_invalid():
    with pytest.raises(ConfigErrors) as exc:
        load_model(Refuses, parse_yaml("n: 1\n", "r.yaml"), "r.yaml")
    assert [e.as_dict() for e in exc.value.errors] == [
        {"file": "r.yaml", "line": None, "field": None, "message": "invalid"}]
    assert str(exc.value) == "r.yaml: invalid"


def test_a_clean_load_returns_the_model_the_paths_set_and_their_lines():
    text = "# a comment\nn: 1\nxs:\n  - 1\n  - 2\n"
    obj, present, lines = load_model(Checked, parse_yaml(text, "c.yaml"), "c.yaml")
    assert obj == Checked(n=1, xs=(1, 2))
    assert present == {"n", "xs"}
    # the root mapping's line is its first key's; a block list's that of its first item
    assert lines == {"": 2, "n": 2, "xs": 4, "xs[0]": 4, "xs[1]": 5}


# ------------------------------------------------------------------ _model


def test_a_node_that_is_not_a_mapping_names_what_it_got_with_line_and_path():
    text = "alpha_m: 1.0\nalpha_s: 2.0\ninner: [1]\ninners:\n  - 5\n  - [1]\n  - 'x'\n"
    assert _errors(Outer, text) == [
        (3, "inner", "expected a mapping of fields, got a list"),
        (5, "inners[0]", "expected a mapping of fields, got the number 5"),
        (6, "inners[1]", "expected a mapping of fields, got a list"),
        (7, "inners[2]", "expected a mapping of fields, got the text 'x'"),
    ]


def test_a_root_that_is_not_a_mapping_has_no_field():
    assert _errors(Outer, "- 1\n- 2\n") == [(1, None, "expected a mapping of fields, got a list")]
    assert _errors(Outer, "\n\nhello\n") == [(3, None, "expected a mapping of fields, got the text 'hello'")]


def test_an_unknown_key_gets_the_one_closest_name_and_the_other_missing_field_is_still_reported():
    # 'alpha' is as close to alpha_m as to alpha_s; only the one suggested is spared "missing"
    text = "alpha: 1.0\nlabel: 12\n"
    assert _errors(Outer, text) == [
        (1, "alpha", "unknown field (did you mean 'alpha_s'?)"),
        (1, "alpha_m", "required field missing"),
        (2, "label", 'expected text, got the number 12; quote it ("12") if it is meant as text'),
    ]


def test_an_unknown_key_with_no_close_name_lists_the_known_fields():
    text = "alpha_m: 1.0\nalpha_s: 2.0\ninner:\n  zzz: 1\n"
    assert _errors(Outer, text) == [(4, "inner.zzz", "unknown field (known fields: depth_m)")]
    assert _errors(Outer, "alpha_m: 1.0\nalpha_s: 2.0\nqqq: 1\n") == [
        (3, "qqq", "unknown field (known fields: alpha_m, alpha_s, label, code, xs, ws, inner, inners)")]


def test_null_values_read_as_absent_and_quoted_null_as_text():
    text = "alpha_m: 1.0\nalpha_s: 2\nlabel: null\ncode: \"null\"\ninner: ~\n"
    obj, present, _ = load_model(Outer, parse_yaml(text, "o.yaml"), "o.yaml")
    assert obj == Outer(alpha_m=1.0, alpha_s=2.0, code="null")
    assert (obj.label, obj.code, obj.inner) == (None, "null", Inner())
    assert present == {"alpha_m", "alpha_s", "code"}


def test_a_required_field_set_to_null_is_missing_at_its_own_line():
    assert _errors(Outer, "alpha_m: 1.0\nlabel: x\nalpha_s: ~\n") == [(3, "alpha_s", "required field missing")]


def test_problems_from_the_model_get_the_line_of_the_item_then_of_the_list_then_of_the_block():
    text = "alpha_m: -1.0\nalpha_s: 2.0\nxs:\n  - 1\n  - 12\n"
    assert _errors(Outer, text) == [
        (1, "alpha_m", "must be > 0.0, got -1.0"),
        (5, "xs[1]", "must be < 10, got 12"),
    ]
    # a rule across fields may name an item the file lacks (-> the list's line) or a
    # field left at its default (-> the line of the block that holds it)
    text = "# a comment\nn: 2\nxs:\n  - 1\n  - 2\n"
    assert _errors(Checked, text) == [
        (4, "xs[9]", "no such item"),
        (2, "m", "m must be set when n > 1"),
    ]


# ------------------------------------------------------------------ _value


def test_a_list_with_a_bad_item_reads_as_missing():
    ctx = fields._Ctx("v.yaml")
    assert fields._value(tuple[int, ...], parse_yaml("[1, x, 3]\n", "v.yaml"), "xs", ctx) is MISSING
    assert [(e.line, e.field, e.message) for e in ctx.errors] == [
        (1, "xs[1]", "expected a whole number, got the text 'x'")]
    ctx = fields._Ctx("v.yaml")
    assert fields._value(tuple[int, ...], parse_yaml("[1, 3]\n", "v.yaml"), "xs", ctx) == (1, 3)
    assert ctx.errors == []


def test_item_type_only_for_tuples_of_any_length():
    assert fields._item_type(tuple[int, ...]) is int
    assert fields._item_type(tuple[Inner, ...]) is Inner
    assert fields._item_type(tuple[int, int]) is None
    assert fields._item_type(tuple[int]) is None
    assert fields._item_type(int) is None


# --------------------------------------------------------------- checks


def test_each_bound_alone_and_two_combined():
    assert _problems(Bounds, ge=0.5, gt=1.0, le=1.5, lt=1.0, band=1.0) == [
        ("ge", "must be >= 1.0, got 0.5"),
        ("gt", "must be > 1.0, got 1.0"),
        ("le", "must be <= 1.0 m, got 1.5"),
        ("lt", "must be < 1.0, got 1.0"),
        ("band", "must be >= 0.0 and < 1.0, got 1.0"),
    ]
    assert _problems(Bounds, band=-0.5) == [("band", "must be >= 0.0 and < 1.0, got -0.5")]
    assert Bounds(ge=1.0, gt=1.5, le=1.0, lt=0.5, band=0.0).band == 0.0


def test_nan_and_infinities_are_refused():
    assert _problems(Outer, alpha_m=1.0, alpha_s=float("nan")) == [("alpha_s", "must be a finite number, got nan")]
    assert _problems(Outer, alpha_m=float("inf"), alpha_s=1.0) == [("alpha_m", "must be a finite number, got inf")]
    assert _problems(Outer, alpha_m=1.0, alpha_s=float("-inf")) == [("alpha_s", "must be a finite number, got -inf")]
    assert _problems(Outer, alpha_m=1.0, alpha_s=0.0, ws=(1.0, float("-inf"))) == [
        ("ws[1]", "must be a finite number, got -inf")]


def test_a_pattern_without_help_is_quoted_in_the_message():
    assert _problems(Outer, alpha_m=1.0, alpha_s=0.0, code="AB") == [("code", "must match [a-z]+, got 'AB'")]


# --------------------------------------------------------- built in code


def test_a_required_field_given_none_in_code():
    with pytest.raises(ModelInvalid) as exc:
        Outer(alpha_m=None, alpha_s=2.0)
    assert exc.value.problems == [("alpha_m", "required field missing")]
    assert str(exc.value) == "alpha_m: required field missing"


def test_lists_given_for_tuple_fields_become_tuples():
    o = Outer(alpha_m=1.0, alpha_s=2.0, xs=[1, 2], ws=[0.5], inners=[Inner(), Inner(depth_m=2.0)])
    assert (type(o.xs), type(o.ws), type(o.inners)) == (tuple, tuple, tuple)
    assert (o.xs, o.ws, o.inners) == ((1, 2), (0.5,), (Inner(), Inner(depth_m=2.0)))


def test_ints_become_floats_in_float_fields_but_bools_do_not():
    o = Outer(alpha_m=1, alpha_s=2, ws=(1, 2.5, 3))
    assert (o.alpha_m, o.alpha_s, o.ws) == (1.0, 2.0, (1.0, 2.5, 3.0))
    assert [type(x) for x in (o.alpha_m, o.alpha_s, *o.ws)] == [float] * 5
    assert type(Outer(alpha_m=1.0, alpha_s=1.0, xs=(1, 2)).xs[0]) is int  # a list of whole numbers stays so
    assert _problems(Outer, alpha_m=1.0, alpha_s=True, ws=(1, True, False)) == [
        ("alpha_s", "expected a number, got True"),
        ("ws[1]", "expected a number, got True"),
        ("ws[2]", "expected a number, got False"),
    ]


def test_a_wrong_type_for_a_list_or_a_nested_model_and_the_fields_after_it_still_checked():
    assert _problems(Outer, alpha_m=1.0, alpha_s=0.0, xs="12", ws=5, inner=3, inners=(Inner(),)) == [
        ("xs", "expected a list, got '12'"),
        ("ws", "expected a list, got 5"),
        ("inner", "expected a Inner, got int"),
    ]
    assert _problems(Outer, alpha_m=1.0, alpha_s=0.0, inner={"depth_m": 1.0}) == [
        ("inner", "expected a Inner, got dict")]


# ----------------------------------------------------------------- writing


def test_non_ascii_text_is_written_as_is():
    o = Outer(alpha_m=1.0, alpha_s=2.0, label="café – Zürich \"Süd\"")
    assert to_yaml(o, comments=False) == (
        "alpha_m: 1.0\nalpha_s: 2.0\nlabel: \"café – Zürich \\\"Süd\\\"\"\ncode: \"ab\"\nxs: []\nws: []\n"
        "inner:\n  depth_m: 1.0\ninners: []\n")
    back, _, _ = load_model(Outer, parse_yaml(to_yaml(o), "w.yaml"), "w.yaml")
    assert back == o


def test_a_value_of_another_type_cannot_be_written():
    for v, name in ((Decimal("1.5"), "Decimal"), (None, "NoneType"), ({"a": 1}, "dict")):
        with pytest.raises(TypeError) as exc:
            fields._yaml_scalar(v)
        assert str(exc.value) == f"cannot write {name}"
