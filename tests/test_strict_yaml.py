"""The strict YAML reader: YAML 1.2 core readings, YAML 1.1 traps refused."""

import pytest

from calib.config.errors import ConfigError
from calib.config.strict_yaml import Mapping, Scalar, Sequence, interpret_scalar, parse_yaml


def plain(text):
    return interpret_scalar(Scalar(text, False, 1))


@pytest.mark.parametrize(
    "text, kind, value",
    [
        ("0.793", "float", 0.793),
        ("1e3", "float", 1000.0),  # PyYAML's YAML 1.1 resolver reads this as a string
        ("-2.5E-3", "float", -0.0025),
        ("42", "int", 42),
        ("0", "int", 0),
        ("true", "bool", True),
        ("False", "bool", False),
        ("~", "null", None),
        ("", "null", None),
        ("TWL-A101", "str", "TWL-A101"),
        ("2026-12-13T09:30:00Z", "str", "2026-12-13T09:30:00Z"),  # not a timestamp object
    ],
)
def test_plain_scalars_read_as_yaml_1_2_core(text, kind, value):
    assert plain(text) == (kind, value)


@pytest.mark.parametrize("text", ["NO", "no", "Yes", "on", "OFF", "y", "N"])
def test_yaml_1_1_booleans_are_ambiguous(text):
    kind, why = plain(text)
    assert kind == "ambiguous" and "YAML 1.1 reads it as a boolean" in why


def test_leading_zero_is_ambiguous_and_explains_octal():
    kind, why = plain("0123")
    assert kind == "ambiguous" and "0123 = 83" in why


@pytest.mark.parametrize("text", ["1:20", ".inf", "-.inf", ".nan", "0x1F", "0o17"])
def test_other_traps_are_ambiguous(text):
    assert plain(text)[0] == "ambiguous"


def test_quoted_text_is_always_a_string():
    assert interpret_scalar(Scalar("NO", True, 1)) == ("str", "NO")
    assert interpret_scalar(Scalar("0123", True, 1)) == ("str", "0123")


def test_parse_keeps_lines_and_structure():
    node = parse_yaml("a: 1\nb:\n  c: [1, 2]\n  d: 'x'\n", "f.yaml")
    assert isinstance(node, Mapping) and node.key_lines == {"a": 1, "b": 2}
    assert isinstance(node.items["b"].items["c"], Sequence)
    assert node.items["b"].items["d"] == Scalar("x", True, 4)


def test_duplicate_keys_are_errors():
    with pytest.raises(ConfigError) as exc:
        parse_yaml("a: 1\nb: 2\na: 3\n", "f.yaml")
    assert str(exc.value) == "f.yaml:3: a: duplicate key (first at line 1)"


def test_syntax_error_names_file_and_line():
    with pytest.raises(ConfigError) as exc:
        parse_yaml("a: 1\nb: [1, 2\nc: 3\n", "f.yaml")
    assert str(exc.value).startswith("f.yaml:") and "YAML syntax error" in str(exc.value)
    assert "\n" not in str(exc.value)


def test_empty_document_is_none():
    assert parse_yaml("", "f.yaml") is None
    assert parse_yaml("# only a comment\n", "f.yaml") is None
