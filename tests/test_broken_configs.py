"""A corpus of broken configs: each gives exit 1 and one line naming file and field.

Every case runs `fleet validate` and a command that would write (`fleet set`)
against a fleet holding the broken file, and proves no file changed.
"""

import re
import subprocess
import sys

import pytest

from conftest import REPO, snapshot

GOOD_TRAIN = (REPO / "fleet_configs" / "trains" / "TWL-EXAMPLE-A.yaml").read_text()
GOOD_STOCK = (REPO / "fleet_configs" / "rolling_stock" / "mtr-m-train-twl.yaml").read_text()


def replace_line(text, key, new):
    out, n = re.subn(rf"^(\s*){key}:.*$", lambda m: m.group(1) + new, text, count=1, flags=re.M)
    assert n == 1, key
    return out


# name -> (file under the fleet, its text, expected field or None, expected message part)
CASES = {
    "syntax error": ("trains/TWL-EXAMPLE-A.yaml", GOOD_TRAIN.replace('stock: "mtr-m-train-twl"', 'stock: [mtr'),
                     None, "YAML syntax error"),
    "empty file": ("trains/TWL-EXAMPLE-A.yaml", "", None, "file is empty"),
    "comments only": ("rolling_stock/mtr-m-train-twl.yaml", "# nothing here\n", None, "file is empty"),
    "not a mapping": ("trains/TWL-EXAMPLE-A.yaml", "- a\n- b\n", None, "expected a mapping of fields"),
    "missing required field": ("rolling_stock/mtr-m-train-twl.yaml",
                               re.sub(r"^window_height_m:.*\n", "", GOOD_STOCK, flags=re.M),
                               "window_height_m", "required field missing"),
    "wrong type": ("trains/TWL-EXAMPLE-A.yaml", replace_line(GOOD_TRAIN, "fx", 'fx: "fast"'),
                   "camera.fx", "expected a number, got the text 'fast'"),
    "number given as quoted text": ("rolling_stock/mtr-m-train-twl.yaml",
                                    replace_line(GOOD_STOCK, "window_height_m", 'window_height_m: "0.793"'),
                                    "window_height_m", "expected a number"),
    "out of range": ("rolling_stock/mtr-m-train-twl.yaml",
                     replace_line(GOOD_STOCK, "window_height_m", "window_height_m: 7.93"),
                     "window_height_m", "must be >= 0.2 and <= 2.5 m, got 7.93"),
    "negative focal length": ("trains/TWL-EXAMPLE-A.yaml", replace_line(GOOD_TRAIN, "fx", "fx: -2950.0"),
                              "camera.fx", "must be > 0.0 px"),
    "pitch out of range": ("trains/TWL-EXAMPLE-A.yaml",
                           replace_line(GOOD_TRAIN, "nominal_pitch_deg", "nominal_pitch_deg: 80"),
                           "mounting.nominal_pitch_deg", "must be between -45.0 and 45.0 deg"),
    "unknown key with typo": ("rolling_stock/mtr-m-train-twl.yaml",
                              GOOD_STOCK.replace("window_height_m:", "window_hieght_m:"),
                              "window_hieght_m", "unknown field (did you mean 'window_height_m'?)"),
    "nested unknown key": ("trains/TWL-EXAMPLE-A.yaml", GOOD_TRAIN.replace("  fy:", "  fyy:"),
                           "camera.fyy", "unknown field (did you mean 'fy'?)"),
    "train naming a missing stock": ("trains/TWL-EXAMPLE-A.yaml",
                                     GOOD_TRAIN.replace('stock: "mtr-m-train-twl"', 'stock: "mtr-m-train-tw"'),
                                     "stock", "names stock 'mtr-m-train-tw', which is not in the fleet's rolling_stock/ (did you mean 'mtr-m-train-twl'?)"),
    "id not matching file name": ("trains/TWL-EXAMPLE-A.yaml",
                                  GOOD_TRAIN.replace('train_id: "TWL-EXAMPLE-A"', 'train_id: "TWL-EXAMPLE-Z"'),
                                  "train_id", "is 'TWL-EXAMPLE-Z' but the file is named 'TWL-EXAMPLE-A.yaml'"),
    "unquoted NO": ("rolling_stock/mtr-m-train-twl.yaml",
                    GOOD_STOCK.replace('name: "MTR M-Train, Tsuen Wan Line"', "name: NO"),
                    "name", 'expected text, got NO (YAML 1.1 reads it as a boolean); quote it ("NO")'),
    "octal-looking id": ("trains/TWL-EXAMPLE-A.yaml", GOOD_TRAIN.replace('train_id: "TWL-EXAMPLE-A"', "train_id: 0123"),
                         "train_id", "0123 = 83"),
    "number as id": ("trains/TWL-EXAMPLE-A.yaml", GOOD_TRAIN.replace('train_id: "TWL-EXAMPLE-A"', "train_id: 101"),
                     "train_id", "expected text, got the number 101"),
    "duplicate key": ("trains/TWL-EXAMPLE-A.yaml", GOOD_TRAIN.replace("  fy:", "  fx:"),
                      "camera.fx" if False else "fx", "duplicate key"),
    "wrong list length": ("trains/TWL-EXAMPLE-A.yaml",
                          replace_line(GOOD_TRAIN, "image_size", "image_size: [1280, 720, 3]"),
                          "camera.image_size", "must have 2 items, got 3"),
    "bool for a number": ("trains/TWL-EXAMPLE-A.yaml", replace_line(GOOD_TRAIN, "pitch_deg", "pitch_deg: true"),
                          "mounting.pitch_deg", "expected a number, got the boolean true"),
    "bad timestamp": ("trains/TWL-EXAMPLE-A.yaml",
                      replace_line(GOOD_TRAIN, "calibrated_at", 'calibrated_at: "last tuesday"'),
                      "camera.calibrated_at", "expected an ISO 8601 date-time"),
    "newer schema version": ("rolling_stock/mtr-m-train-twl.yaml",
                             replace_line(GOOD_STOCK, "schema_version", "schema_version: 7"),
                             "schema_version", "newer than this tool reads"),
    "unknown target type": ("targets/aprilgrid-6x6.yaml", 'target_type: "circlegrid"\n', "target_type",
                            "must be one of aprilgrid, checkerboard, charuco"),
}


@pytest.mark.parametrize("name", sorted(CASES))
def test_broken_config_gives_exit_1_and_one_line(name, fleet):
    rel, text, field, message = CASES[name]
    path = fleet.root / rel
    path.write_text(text)
    before = snapshot(fleet.root)

    r = fleet("validate")
    assert r.exit_code == 1, r.stdout + r.stderr
    lines = [ln for ln in r.stderr.splitlines() if ln.startswith("error:")]
    assert len(lines) == 1, r.stderr
    line = lines[0]
    assert str(path) in line
    if field:
        assert f": {field}: " in line
    assert message in line
    assert "Traceback" not in r.stderr + r.stdout

    # a command that writes refuses too, with the same kind of line
    train = "TWL-EXAMPLE-A"
    r = fleet("set", train, "mounting.pitch_tolerance_deg=0.4")
    after = snapshot(fleet.root)
    if rel.startswith("trains/"):
        assert r.exit_code == 1
        assert len(r.stderr.strip().splitlines()) == 1 and str(path) in r.stderr
        assert after == before
    else:  # the train itself is whole: only it may change, the broken file never
        changed = {k for k in before.keys() | after.keys() if before.get(k) != after.get(k)}
        assert changed <= {f"trains/{train}.yaml"}, changed
        assert after[rel] == before[rel]
        if r.exit_code != 0:
            assert after == before


def test_json_error_is_one_object_with_file_line_and_field(fleet):
    p = fleet.root / "trains" / "TWL-EXAMPLE-A.yaml"
    p.write_text(replace_line(GOOD_TRAIN, "fx", "fx: -1.0"))
    out = fleet.json("show", "TWL-EXAMPLE-A", code=1)
    assert out["ok"] is False and out["exit_code"] == 1
    (err,) = out["errors"]
    assert err["file"] == str(p) and err["field"] == "camera.fx" and err["line"] == GOOD_TRAIN[:GOOD_TRAIN.index("  fx:")].count("\n") + 1


def test_real_command_prints_no_traceback(fleet):
    (fleet.root / "rolling_stock" / "mtr-m-train-twl.yaml").write_text(GOOD_STOCK.replace("window_height_m:", "window_hieght_m:"))
    before = snapshot(fleet.root)
    r = subprocess.run([sys.executable, "-c", "from calib.fleet_cli import main; main()", "validate", "--fleet",
                        str(fleet.root)], capture_output=True, text=True)
    assert r.returncode == 1
    assert r.stderr.strip().count("\n") == 0 and "Traceback" not in r.stderr
    assert "rolling_stock/mtr-m-train-twl.yaml:" in r.stderr and "window_hieght_m" in r.stderr
    assert snapshot(fleet.root) == before
