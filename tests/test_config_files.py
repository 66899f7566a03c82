"""``calib.config.files``: a config's text read with the file named in every refusal, and written whole, stamped,
headed, loaded back before it lands, with what people added by hand kept."""

import dataclasses
import locale
import re
import sys
from datetime import datetime, timezone

import pytest
from conftest import SHIPPED_FLEET

from calib.config import files
from calib.config.errors import ConfigError
from calib.config.files import load_line, load_target, load_train, read_config_text, utc_now_iso, write_config

TRAIN = SHIPPED_FLEET / "trains" / "TWL-EXAMPLE-A.yaml"
TARGET = SHIPPED_FLEET / "targets" / "checkerboard-9x6.yaml"


def test_now_is_utc_to_the_second_with_a_z():
    got = utc_now_iso()
    assert re.fullmatch(r"\d{4}-\d\d-\d\dT\d\d:\d\d:\d\dZ", got)
    at = datetime.strptime(got, "%Y-%m-%dT%H:%M:%SZ").replace(tzinfo=timezone.utc)
    assert abs((datetime.now(timezone.utc) - at).total_seconds()) < 5


@pytest.mark.parametrize("make, message", [
    (lambda d: d / "missing.yaml", "file not found"),
    (lambda d: d, "is a directory, expected a YAML file"),
    (lambda d: (d / "latin1.yaml").write_bytes(b"notes: \xe9t\xe9\n") and d / "latin1.yaml", "not UTF-8 text"),
    (lambda d: (d / "plain.yaml").write_text("a: 1\n") and d / "plain.yaml" / "x.yaml", "cannot read: Not a directory"),
])
def test_a_config_that_cannot_be_read_is_refused_naming_the_file_and_why(tmp_path, make, message):
    path = make(tmp_path)
    with pytest.raises(ConfigError) as exc:
        read_config_text(path)
    assert exc.value.as_dict() == {"file": str(path), "line": None, "field": None, "message": message}
    assert read_config_text(TRAIN) == TRAIN.read_text(encoding="utf-8")


def test_a_write_with_a_command_stamps_the_train_and_one_without_does_not(tmp_path):
    train = load_train(TRAIN).model
    plain = write_config(tmp_path / "a.yaml", train, None)
    assert plain == train and load_train(tmp_path / "a.yaml").model == train
    stamped = write_config(tmp_path / "b.yaml", train, "fleet set X")
    assert stamped.last_write.command == "fleet set X"
    assert abs((datetime.now(timezone.utc) - datetime.strptime(stamped.last_write.at, "%Y-%m-%dT%H:%M:%SZ")
                .replace(tzinfo=timezone.utc)).total_seconds()) < 5
    assert stamped == dataclasses.replace(train, last_write=stamped.last_write) == load_train(tmp_path / "b.yaml").model
    # a target has no last_write: a command changes nothing in it
    target = load_target(TARGET).model
    assert write_config(tmp_path / "t.yaml", target, "calib x") == target == load_target(tmp_path / "t.yaml").model


@pytest.mark.parametrize("src, loader, first", [
    (TRAIN, load_train, "Train camera config: intrinsics, mounting, stocks it ranges against."),
    (TARGET, load_target, "Calibration target (Kalibr's target format)."),
])
def test_a_new_file_is_headed_by_its_kind_the_schema_version_and_the_hand_edit_rule(tmp_path, src, loader, first):
    path = tmp_path / "deep" / "new" / "dir" / "c.yaml"  # its folders made
    write_config(path, loader(src).model, None)
    assert path.read_text().splitlines()[:3] == [
        f"# {first}", f"# Schema version {files.SCHEMA_VERSION}; field reference: docs/configuration.md.",
        "# Comments and layout added by hand are kept when the tools write the file."]


def test_a_text_that_does_not_load_back_is_never_written(tmp_path, monkeypatch):
    path = tmp_path / "t.yaml"
    path.write_text(TARGET.read_text())
    before = path.read_bytes()
    target = load_target(TARGET).model
    monkeypatch.setattr(files, "to_yaml", lambda model, header: TARGET.read_text().replace("0.05", "0.06"))
    with pytest.raises(RuntimeError) as exc:
        write_config(path, target, None)
    assert str(exc.value) == f"refusing to write {path}: the text does not load back to the same values"
    assert path.read_bytes() == before


def test_a_file_ruamel_cannot_read_is_written_afresh(tmp_path):
    """On disk a duplicate key (the strict loader refuses it too, ruamel will not merge into it): the write
    regenerates the whole text, which loads."""
    path = tmp_path / "t.yaml"
    path.write_text(TARGET.read_text() + "notes: one\nnotes: two\n")
    target = load_target(TARGET).model
    write_config(path, target, None)
    assert load_target(path).model == target and path.read_text().count("notes:") == 1


def test_hand_comments_with_non_ascii_text_are_kept_in_the_c_locale(tmp_path):
    if sys.flags.utf8_mode:
        pytest.skip("Python's UTF-8 mode: the default encoding is UTF-8 in every locale")
    path = tmp_path / "t.yaml"
    path.write_text(TARGET.read_text(encoding="utf-8") + "# board bought 2026, 5 cm ± 0.01 mm\n", encoding="utf-8")
    target = load_target(TARGET).model
    was = locale.setlocale(locale.LC_CTYPE)
    locale.setlocale(locale.LC_CTYPE, "C")
    try:
        write_config(path, dataclasses.replace(target, notes="re-measured"), None)
    finally:
        locale.setlocale(locale.LC_CTYPE, was)
    text = path.read_text(encoding="utf-8")
    assert "# board bought 2026, 5 cm ± 0.01 mm" in text and load_target(path).model.notes == "re-measured"


LINE = SHIPPED_FLEET / "lines" / "turnout-example.yaml"


def _refusal(path, loader=load_target):
    with pytest.raises(ConfigError) as exc:
        loader(path)
    return exc.value.as_dict()


@pytest.mark.parametrize("text, line, field, message", [
    ("", None, None, "file is empty"),
    ("# only a comment\n", None, None, "file is empty"),
    ("\n- a\n- b\n", 2, None, "expected a mapping of fields at the top level"),
    ("schema_version: x\n", 1, "schema_version", "expected a whole number"),
    ("a: 1\nschema_version: [4]\n", 2, "schema_version", "expected a whole number"),
    ("a: 1\nschema_version: 0\n", 2, "schema_version", "must be >= 1, got 0"),
    ("a: 1\nschema_version: 9\n", 2, "schema_version", "is 9, newer than this tool reads (4): upgrade the tool"),
    ("schema_version: 4\ntargetCols: 9\n", 1, "target_type",
     "required field missing (one of aprilgrid, checkerboard, charuco)"),
    ("schema_version: 4\n\ntarget_type: board\n", 3, "target_type",
     "must be one of aprilgrid, checkerboard, charuco, got 'board'"),
    ("schema_version: 4\ntarget_type: [a]\n", 2, "target_type",
     "must be one of aprilgrid, checkerboard, charuco, got Sequence(items=[Scalar(text='a', quoted=False, line=2)], "
     "line=2, flow=True)"),
])
def test_a_target_that_does_not_fit_is_refused_at_its_line_and_field(tmp_path, text, line, field, message):
    path = tmp_path / "t.yaml"
    path.write_text(text)
    assert _refusal(path) == {"file": str(path), "line": line, "field": field, "message": message}


def test_an_old_line_file_is_migrated_and_one_older_than_its_first_migration_is_refused(tmp_path):
    text = LINE.read_text()
    v3 = tmp_path / "v3.yaml"
    v3.write_text(text.replace("schema_version: 4", "schema_version: 3"))
    assert load_line(v3).model == load_line(LINE).model  # the line kind's migration from 3
    v2 = tmp_path / "v2.yaml"
    v2.write_text(text.replace("schema_version: 4", "schema_version: 2"))
    assert _refusal(v2, load_line) == {"file": str(v2), "line": 4, "field": "schema_version",
                                       "message": "no migration from version 2"}
    old_target = tmp_path / "t1.yaml"  # a target of version 1 goes through the target kind's migrations
    old_target.write_text(TARGET.read_text().replace("schema_version: 4", "schema_version: 1"))
    assert load_target(old_target).model == load_target(TARGET).model


def test_a_line_writes_with_its_own_header(tmp_path):
    path = tmp_path / "l.yaml"
    write_config(path, load_line(LINE).model, None)
    assert path.read_text().splitlines()[0] == ("# Line: track geometry in a local ground frame, turnouts, protected "
                                                "zones, fixed occluders.")


def test_a_text_that_does_not_even_parse_is_never_written(tmp_path, monkeypatch):
    path = tmp_path / "t.yaml"
    monkeypatch.setattr(files, "to_yaml", lambda model, header: "target_type: [checkerboard\n")
    with pytest.raises(RuntimeError, match="does not load back"):
        write_config(path, load_target(TARGET).model, None)
    assert not path.exists()


def test_a_config_is_read_as_utf8_in_the_c_locale(tmp_path):
    if sys.flags.utf8_mode:
        pytest.skip("Python's UTF-8 mode: the default encoding is UTF-8 in every locale")
    path = tmp_path / "t.yaml"
    path.write_text(TARGET.read_text(encoding="utf-8") + "# 5 cm ± 0.01 mm\n", encoding="utf-8")
    was = locale.setlocale(locale.LC_CTYPE)
    locale.setlocale(locale.LC_CTYPE, "C")
    try:
        assert read_config_text(path).endswith("# 5 cm ± 0.01 mm\n")
    finally:
        locale.setlocale(locale.LC_CTYPE, was)
