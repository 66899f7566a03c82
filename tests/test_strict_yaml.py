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


@pytest.mark.parametrize("text, octal", [("-0123", "83"), ("+0017", "15"), ("00", "0"), ("001234567", "342391"),
                                         ("089", "text"), ("0128", "text")])
def test_a_leading_zero_is_explained_whatever_the_sign_and_digits(text, octal):
    """What YAML 1.1 makes of it: the octal value of the digits (the sign apart), or text where a digit is 8 or
    9; a lone 0 (signed or not) is zero."""
    assert plain(text) == ("ambiguous", f"{text} (YAML 1.1 reads a leading zero as octal: {text} = {octal})")
    assert plain("-0") == ("int", 0) and plain("+7") == ("int", 7)


def test_a_number_too_large_for_a_float_is_ambiguous_not_infinite():
    assert plain("1e999") == ("ambiguous", "1e999 (not a finite number)")
    assert plain("-1e999") == ("ambiguous", "-1e999 (not a finite number)")


def test_block_scalars_are_text_and_flow_sequences_are_marked():
    node = parse_yaml("lit: |\n  NO\nfold: >\n  0123\nplain: NO\nflow: [1, 2]\nblock:\n  - 1\ndq: \"NO\"\n"
                      "sq: 'NO'\nm:\n  k: 1\n", "f.yaml")
    assert node.items["dq"] == Scalar("NO", True, 9) and node.items["sq"] == Scalar("NO", True, 10)
    assert node.line == 1 and node.items["m"].line == 12  # a mapping's line: its first key's
    assert node.items["lit"] == Scalar("NO\n", True, 1) and node.items["fold"] == Scalar("0123\n", True, 3)
    assert node.items["plain"] == Scalar("NO", False, 5)
    assert node.items["flow"].flow is True and node.items["block"].flow is False
    assert node.items["flow"] == Sequence([Scalar("1", False, 6), Scalar("2", False, 6)], 6, True)


def test_errors_deep_in_the_tree_name_the_file_and_the_line():
    for text, line in (("a:\n  - 1\n  - {b: 1, b: 2}\n", 3), ("a:\n  b:\n    c: 1\n    c: 2\n", 4)):
        with pytest.raises(ConfigError) as exc:
            parse_yaml(text, "deep.yaml")
        assert (exc.value.file, exc.value.line) == ("deep.yaml", line) and "duplicate key" in exc.value.message


def test_a_key_that_is_not_a_plain_name_is_refused_at_its_line():
    with pytest.raises(ConfigError) as exc:
        parse_yaml("a: 1\n? [x, y]\n: 2\n", "k.yaml")
    assert exc.value.as_dict() == {"file": "k.yaml", "line": 2, "field": None,
                                   "message": "mapping keys must be plain names"}


@pytest.mark.skipif(not hasattr(__import__("yaml"), "CSafeLoader"), reason="libyaml's words (the parser we use)")
def test_a_syntax_error_says_libyamls_context_and_problem_at_the_problems_line():
    with pytest.raises(ConfigError) as exc:
        parse_yaml("a: 1\nb: 2\n  c: 3\n", "s.yaml")  # line 3: a mapping value where none may be
    assert exc.value.as_dict() == {"file": "s.yaml", "line": 3, "field": None,
                                   "message": "YAML syntax error: mapping values are not allowed in this context"}
    with pytest.raises(ConfigError) as exc:
        parse_yaml("a: [1, 2\nb: 3\n", "s.yaml")
    assert exc.value.line == 2  # where the sequence should have ended
    assert exc.value.message == ("YAML syntax error: while parsing a flow sequence did not find expected ',' or ']'")


def test_an_unreadable_character_is_a_syntax_error_naming_the_file():
    with pytest.raises(ConfigError) as exc:
        parse_yaml("a: 1\x07\n", "c.yaml")
    assert (exc.value.file, exc.value.line, exc.value.field) == ("c.yaml", None, None)
    assert exc.value.message.startswith("YAML syntax error: unacceptable character #x0007")


def test_a_node_of_no_known_kind_is_refused_at_its_line():
    from types import SimpleNamespace

    from calib.config.strict_yaml import _convert

    for mark, line in ((SimpleNamespace(line=4), 5), (None, None)):
        with pytest.raises(ConfigError) as exc:
            _convert(SimpleNamespace(start_mark=mark), "n.yaml")
        assert exc.value.as_dict() == {"file": "n.yaml", "line": line, "field": None,
                                       "message": "unsupported YAML node SimpleNamespace"}


def test_a_syntax_error_without_a_place_is_said_without_a_line(monkeypatch):
    import yaml

    from calib.config import strict_yaml

    def compose(text, Loader):
        raise yaml.MarkedYAMLError(context="while reading", problem="something broke")

    monkeypatch.setattr(strict_yaml.yaml, "compose", compose)
    with pytest.raises(ConfigError) as exc:
        parse_yaml("a: 1\n", "p.yaml")
    assert exc.value.as_dict() == {"file": "p.yaml", "line": None, "field": None,
                                   "message": "YAML syntax error: while reading something broke"}
