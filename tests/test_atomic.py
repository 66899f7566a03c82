"""``atomic_write_text``: the old file or the new one, never a mix (issue 20), its temp file where the next
writer knows to find it, modes and encoding as a config needs."""

import os
import re
import stat
import sys

import pytest

from calib.config import atomic
from calib.config.atomic import atomic_write_text


def _renames(monkeypatch) -> list[tuple[str, str]]:
    """Each ``os.replace`` the write makes, (from, to), made for real."""
    seen = []
    real = os.replace

    def replace(src, dst):
        seen.append((str(src), str(dst)))
        real(src, dst)

    monkeypatch.setattr(atomic.os, "replace", replace)
    return seen


def test_the_new_text_comes_by_a_rename_of_a_temp_file_beside_the_target_named_for_it(tmp_path, monkeypatch):
    target = tmp_path / "TWL-1.yaml"
    target.write_text("old\n")
    renames = _renames(monkeypatch)
    atomic_write_text(target, "new\n")
    assert target.read_text() == "new\n"
    (src, dst), = renames
    assert dst == str(target)
    # beside the target (a rename across file systems is a copy), and what config_lock removes after a kill
    assert os.path.dirname(src) == str(tmp_path)
    assert re.fullmatch(r"\.TWL-1\.yaml\.[a-z0-9_]{8}\.tmp", os.path.basename(src))
    assert atomic._TEMP_NAME.fullmatch(os.path.basename(src)[len(".TWL-1.yaml."):])
    assert sorted(p.name for p in tmp_path.iterdir()) == ["TWL-1.yaml"]  # nothing left beside it


def test_a_file_keeps_its_mode_and_a_new_one_is_0644(tmp_path):
    kept = tmp_path / "private.yaml"
    kept.write_text("old\n")
    kept.chmod(0o600)
    atomic_write_text(kept, "new\n")
    assert stat.S_IMODE(kept.stat().st_mode) == 0o600
    kept.chmod(0o640)
    atomic_write_text(kept, "newer\n")
    assert stat.S_IMODE(kept.stat().st_mode) == 0o640
    made = tmp_path / "new.yaml"
    atomic_write_text(made, "x: 1\n")
    assert stat.S_IMODE(made.stat().st_mode) == 0o644 and made.read_text() == "x: 1\n"


def test_a_write_that_fails_leaves_the_old_file_and_no_temp_file(tmp_path):
    target = tmp_path / "t.yaml"
    target.write_text("old\n")
    with pytest.raises(UnicodeEncodeError):
        atomic_write_text(target, "a lone surrogate \ud800 cannot be UTF-8\n")
    assert target.read_text() == "old\n"
    assert [p.name for p in tmp_path.iterdir()] == ["t.yaml"]


def test_the_text_is_written_as_utf8_whatever_the_locale(tmp_path):
    """In the C locale Python's default encoding is ASCII: a description with a degree sign is still written, as
    UTF-8."""
    import locale

    if sys.flags.utf8_mode:
        pytest.skip("Python's UTF-8 mode: the default encoding is UTF-8 in every locale")
    target = tmp_path / "t.yaml"
    was = locale.setlocale(locale.LC_CTYPE)
    locale.setlocale(locale.LC_CTYPE, "C")
    try:
        assert locale.getpreferredencoding(False).lower() not in ("utf-8", "utf8")
        atomic_write_text(target, "description: pitch 8\u00b0 down\n")
    finally:
        locale.setlocale(locale.LC_CTYPE, was)
    assert target.read_bytes() == "description: pitch 8\u00b0 down\n".encode("utf-8")
