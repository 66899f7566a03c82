"""The fleet CLI end to end on a private copy of the shipped fleet."""

import json
import re
import subprocess
import sys

import pytest

from calib.config.files import load_train
from conftest import snapshot


def test_validate_and_list_the_shipped_fleet(fleet):
    out = fleet.json("validate")
    assert out["ok"] is True and out["errors"] == [] and out["checked"] == {"rolling_stock": 1, "trains": 2, "targets": 4, "lines": 1}
    rows = {r["train_id"]: r for r in fleet.json("list")["trains"]}
    assert rows["TWL-EXAMPLE-A"]["calibrated"] is True and rows["TWL-EXAMPLE-A"]["within_tolerance"] is True
    assert rows["TWL-EXAMPLE-B"]["attention"] == ["uncalibrated", "pitch not measured"]
    r = fleet("list")
    assert r.exit_code == 0 and "TWL-EXAMPLE-B" in r.stdout and "uncalibrated" in r.stdout


def test_validate_takes_a_directory_argument(fleet):
    from calib.fleet_cli import app
    from conftest import run_cli

    r = run_cli(app, "fleet", ["validate", str(fleet.root)])
    assert r.exit_code == 0 and "ok:" in r.stdout


def test_fleet_dir_from_environment(fleet, monkeypatch):
    monkeypatch.setenv("FLEET_CONFIGS", str(fleet.root))
    from calib.fleet_cli import app
    from conftest import run_cli

    r = run_cli(app, "fleet", ["list", "--json"])
    assert r.exit_code == 0 and json.loads(r.stdout)["fleet"] == str(fleet.root)


def test_missing_fleet_dir_is_one_clear_line(tmp_path, fleet):
    r = fleet("list", "--fleet", str(tmp_path / "nope"))
    assert r.exit_code == 1
    assert r.stderr.strip() == f"error: {tmp_path / 'nope'}: fleet directory not found (use --fleet DIR or set $FLEET_CONFIGS)"


def test_new_show_and_json_has_the_yaml_structure(fleet):
    out = fleet.json("new", "TWL-C201", "--stock", "mtr-m-train-twl", "--nominal-pitch-deg", "5", "--height-above-rail-m", "3.5")
    assert out["train"]["mounting"]["nominal_pitch_deg"] == 5.0
    shown = fleet.json("show", "TWL-C201")
    text = (fleet.root / "trains" / "TWL-C201.yaml").read_text()
    assert list(shown)[:4] == ["schema_version", "train_id", "stock", "target_stocks"]
    assert shown["target_stocks"] == ["mtr-m-train-twl"] and "camera" not in shown
    assert shown["last_write"]["command"].startswith("fleet new TWL-C201")
    assert "# [deg] design pitch" in text  # the file describes itself


def test_show_says_where_each_setting_came_from(fleet):
    (fleet.root / "trains" / "HAND.yaml").write_text(
        'train_id: "HAND"\nstock: "mtr-m-train-twl"\ntarget_stocks: ["mtr-m-train-twl"]\nmounting:\n  pitch_tolerance_deg: 0.3\n')
    r = fleet("show", "HAND")
    rows = {ln.split()[0]: ln.split()[-2:] for ln in r.stdout.splitlines()[2:] if ln.strip() and "  " in ln}
    assert rows["mounting.pitch_tolerance_deg"] == ["train", "file"]
    assert rows["mounting.nominal_pitch_deg"][-1] == "default"
    assert rows["schema_version"][-1] == "default"


def test_new_refuses_existing_train_and_unknown_stock(fleet):
    before = snapshot(fleet.root)
    r = fleet("new", "TWL-EXAMPLE-A", "--stock", "mtr-m-train-twl")
    assert r.exit_code == 1 and "already exists" in r.stderr
    r = fleet("new", "TWL-X", "--stock", "mtr-m-train-tw")
    assert r.exit_code == 1 and "did you mean 'mtr-m-train-twl'" in r.stderr
    r = fleet("new", "bad id", "--stock", "mtr-m-train-twl")
    assert r.exit_code == 1 and "train_id: must be 1-64 letters" in r.stderr
    assert snapshot(fleet.root) == before


def test_show_unknown_train_suggests(fleet):
    r = fleet("show", "TWL-EXAMPLE-Q")
    assert r.exit_code == 1 and r.stderr.count("\n") == 1
    assert "no train 'TWL-EXAMPLE-Q' in this fleet (did you mean 'TWL-EXAMPLE-" in r.stderr


def test_set_changes_fields_atomically_and_records_the_command(fleet):
    out = fleet.json("set", "TWL-EXAMPLE-B", "mounting.pitch_tolerance_deg=0.25", "description='spare cab, roof camera'")
    assert {c["field"] for c in out["changed"]} == {"mounting.pitch_tolerance_deg", "description"}
    t = load_train(fleet.root / "trains" / "TWL-EXAMPLE-B.yaml").model
    assert t.mounting.pitch_tolerance_deg == 0.25 and t.description == "spare cab, roof camera"
    assert t.last_write.command.startswith("fleet set TWL-EXAMPLE-B")
    # flow lists and removing an optional field
    fleet.json("set", "TWL-EXAMPLE-A", "camera.image_size=[1920, 1080]", "camera.cx=959.5", "camera.cy=539.5",
               "camera.target=")
    t = load_train(fleet.root / "trains" / "TWL-EXAMPLE-A.yaml").model
    assert t.camera.image_size == (1920, 1080) and t.camera.target is None


@pytest.mark.parametrize("assignment, message", [
    ("camera.fx=-5", "camera.fx: must be > 0.0 px, got -5.0"),
    ("camera.fx=fast", "camera.fx: expected a number, got the text 'fast'"),
    ("camera.fxx=3000", "camera.fxx: unknown field (did you mean 'fx'?)"),
    ("mounting.pitch_deg=NO", "mounting.pitch_deg: expected a number, got NO (YAML 1.1 reads it as a boolean)"),
    ("mounting.pitch_deg=", "pitch_deg and roll_deg are measured together"),
    ("stock=other", "stock: names stock 'other', which is not in the fleet's rolling_stock/"),
    ("target_stocks=[]", "target_stocks: must have at least 1 item(s), got 0"),
    ("history=[]", "history: is managed by the tools and cannot be set by hand"),
    ("train_id='X'", "train_id: is managed by the tools"),
    ("camera.image_size=[1280]", "camera.image_size: must have 2 items, got 1"),
    ("camera.cx=2000", "camera.cx: must lie inside the image"),
    ("camera.fx", "expected key.path=value"),
    ("camera.fx={a: 1}", "value must be a scalar or a flow list"),
    ("camera.fx.deeper=1", "camera.fx: is a value, not a group of fields"),
])
def test_set_with_a_bad_value_changes_nothing(fleet, assignment, message):
    before = snapshot(fleet.root)
    r = fleet("set", "TWL-EXAMPLE-A", "mounting.pitch_tolerance_deg=0.3", assignment)
    assert r.exit_code == 1, r.stdout
    assert len(r.stderr.strip().splitlines()) == 1 and message in r.stderr, r.stderr
    assert "TWL-EXAMPLE-A.yaml" in r.stderr
    assert snapshot(fleet.root) == before


def test_set_on_uncalibrated_train_cannot_half_create_a_camera(fleet):
    before = snapshot(fleet.root)
    r = fleet("set", "TWL-EXAMPLE-B", "camera.fx=2950")
    assert r.exit_code == 1 and "camera.image_size: required field missing" in r.stderr
    assert snapshot(fleet.root) == before


def test_history_and_revert(fleet):
    path = fleet.root / "trains" / "TWL-EXAMPLE-A.yaml"
    original = load_train(path).model
    fleet.json("set", "TWL-EXAMPLE-A", "camera.fx=2960.0", "camera.fy=2960.0")
    changed = load_train(path).model
    assert changed.camera.fx == 2960.0 and len(changed.history) == 1
    assert changed.history[0].camera == original.camera
    # the pitch was measured with the old intrinsics: list says so
    rows = {r["train_id"]: r for r in fleet.json("list", "--stale-pitch")["trains"]}
    assert list(rows) == ["TWL-EXAMPLE-A"]
    assert "pitch measured with other intrinsics" in rows["TWL-EXAMPLE-A"]["attention"]

    h = fleet.json("history", "TWL-EXAMPLE-A")
    assert h["current"]["intrinsics_id"] == changed.camera.intrinsics_id
    assert h["history"][0]["intrinsics_id"] == original.camera.intrinsics_id

    fleet.json("revert", "TWL-EXAMPLE-A")
    back = load_train(path).model
    assert back.camera == original.camera and back.mounting == original.mounting
    assert back.history[-1].camera == changed.camera  # the replaced one is kept
    assert fleet.json("list", "--stale-pitch")["trains"] == []


def test_revert_without_history_is_an_error(fleet):
    before = snapshot(fleet.root)
    r = fleet("revert", "TWL-EXAMPLE-B")
    assert r.exit_code == 1 and "history: is empty: nothing to revert to" in r.stderr
    assert snapshot(fleet.root) == before


def test_list_filters(fleet):
    fleet.json("set", "TWL-EXAMPLE-A", "mounting.pitch_deg=8.9", "mounting.roll_deg=0.1")
    assert [r["train_id"] for r in fleet.json("list", "--out-of-tolerance")["trains"]] == ["TWL-EXAMPLE-A"]
    assert [r["train_id"] for r in fleet.json("list", "--uncalibrated")["trains"]] == ["TWL-EXAMPLE-B"]
    assert [r["train_id"] for r in fleet.json("list", "--attention")["trains"]] == ["TWL-EXAMPLE-A", "TWL-EXAMPLE-B"]
    assert [r["train_id"] for r in fleet.json("list", "--older-than-days", "1")["trains"]] == ["TWL-EXAMPLE-A"]
    assert fleet.json("list", "--older-than-days", "100000")["trains"] == []


def test_diff_two_trains_and_two_files(fleet):
    out = fleet.json("diff", "TWL-EXAMPLE-A", "TWL-EXAMPLE-B")
    fields = {d["field"] for d in out["differences"]}
    assert {"train_id", "camera.fx", "mounting.pitch_deg"} <= fields and "last_write.at" not in fields
    a = fleet.root / "trains" / "TWL-EXAMPLE-A.yaml"
    out = fleet.json("diff", str(a), str(a))
    assert out["same"] is True
    s = fleet.root / "rolling_stock" / "mtr-m-train-twl.yaml"
    r = fleet("diff", str(a), str(s))
    assert r.exit_code == 1 and "nothing to compare" in r.stderr
    r = fleet("diff", "TWL-EXAMPLE-A", "TWL-EXAMPLE-B")
    assert r.exit_code == 0 and "camera.fx" in r.stdout


def test_stock_add_show_list(fleet):
    out = fleet.json("stock", "add", "demo-b", "--name", "Demo stock B", "--window-height-m", "0.9",
                     "--window-width-m", "1.1", "--window-pitch-m", "2.0", "--car-length-m", "20")
    assert out["stock"]["window_height_m"] == 0.9
    assert fleet.json("stock", "show", "demo-b")["window_pitch_m"] == 2.0
    ids = [s["stock_id"] for s in fleet.json("stock", "list")["rolling_stock"]]
    assert ids == ["demo-b", "mtr-m-train-twl"]
    before = snapshot(fleet.root)
    r = fleet("stock", "add", "demo-c", "--name", "x", "--window-height-m", "3")
    assert r.exit_code == 1 and "window_height_m: must be >= 0.2 and <= 2.5 m, got 3.0" in r.stderr
    assert snapshot(fleet.root) == before
    # a train may now range against it
    fleet.json("set", "TWL-EXAMPLE-A", "target_stocks=[mtr-m-train-twl, demo-b]")
    assert fleet.json("validate")["ok"] is True


def test_schema_export(fleet):
    out = fleet.json("schema", "train")
    assert out["title"] == "Train" and "camera" in out["properties"]
    r = fleet("schema", "nonsense")
    assert r.exit_code == 2


def test_every_command_prints_one_json_object(fleet):
    for args in (["validate"], ["list"], ["show", "TWL-EXAMPLE-A"], ["stock", "list"], ["history", "TWL-EXAMPLE-A"],
                 ["diff", "TWL-EXAMPLE-A", "TWL-EXAMPLE-B"], ["schema"]):
        fleet.json(*args)


def test_usage_errors_exit_2_even_with_json(fleet):
    r = subprocess.run([sys.executable, "-c", "from calib.fleet_cli import main; main()", "show", "--json",
                        "--no-such-option"], capture_output=True, text=True)
    assert r.returncode == 2
    assert json.loads(r.stdout)["exit_code"] == 2 and "Traceback" not in r.stderr


def test_train_config_finds_its_fleet_and_requires_calibration(fleet, tmp_path):
    from calib.config.errors import ConfigError
    from calib.config.fleet import fleet_dir_of_train_file, open_train_config, require_camera

    a = fleet.root / "trains" / "TWL-EXAMPLE-A.yaml"
    assert fleet_dir_of_train_file(a) == fleet.root.resolve()
    loaded, fd = open_train_config(a)
    assert fd.root == fleet.root.resolve() and require_camera(loaded).fx > 0
    loaded, _ = open_train_config(fleet.root / "trains" / "TWL-EXAMPLE-B.yaml")
    with pytest.raises(ConfigError, match="train 'TWL-EXAMPLE-B' has no camera calibration yet: run `calib intrinsics`"):
        require_camera(loaded)
    # a train file outside a fleet: its stocks cannot be found unless --fleet says where
    lone = tmp_path / "elsewhere" / "TWL-EXAMPLE-A.yaml"
    lone.parent.mkdir()
    lone.write_bytes(a.read_bytes())
    with pytest.raises(ValueError, match="names stock 'mtr-m-train-twl', which is not in the fleet's rolling_stock/"):
        open_train_config(lone)
    assert open_train_config(lone, fleet.root)[0].model.train_id == "TWL-EXAMPLE-A"


def test_a_write_keeps_the_comments_and_layout_people_added(fleet):
    """Hand-written comments, a blank line and a note beside a value survive `fleet set` of that value and of
    others; the file still loads strictly to what was set."""
    from calib.config.files import load_train

    path = fleet.root / "trains" / "TWL-EXAMPLE-A.yaml"
    text = path.read_text()
    text = text.replace("\nmounting:", "\n# checked on site by J. Doe, 2026-11-30\n\nmounting:", 1)
    text = re.sub(r"  height_above_rail_m: 3\.5 .*", "  height_above_rail_m: 3.5  # measured with a tape, +-1 cm", text, 1)
    assert "J. Doe" in text and "with a tape" in text
    path.write_text(text)
    assert fleet("set", "TWL-EXAMPLE-A", "mounting.height_above_rail_m=3.52", "description=hand-kept").exit_code == 0
    after = path.read_text()
    assert "# checked on site by J. Doe, 2026-11-30\n\nmounting:  # camera mounting" in after
    assert re.search(r"height_above_rail_m: 3\.52 +# measured with a tape, \+-1 cm", after)  # the note's column kept
    t = load_train(path).model
    assert t.mounting.height_above_rail_m == 3.52 and t.description == "hand-kept"
    # a field removed (an empty value) goes, a field new to the file comes with its schema comment
    assert fleet("set", "TWL-EXAMPLE-A", "mounting.height_above_rail_m=").exit_code == 0
    assert "\n  height_above_rail_m:" not in path.read_text() and "# checked on site" in path.read_text()
    assert load_train(path).model.mounting.height_above_rail_m is None
    assert fleet("set", "TWL-EXAMPLE-A", "mounting.height_above_rail_m=3.6").exit_code == 0
    assert re.search(r"height_above_rail_m: 3\.6 +# \[m\]", path.read_text())


def test_list_prints_an_aligned_table_with_yes_no_and_dashes(fleet):
    """The text table: a header, one row a train, each column as wide as its widest cell (two spaces between),
    yes / no for true and false, - where nothing is known; no trailing spaces."""
    r = fleet("list")
    assert r.exit_code == 0
    lines = r.stdout.rstrip("\n").splitlines()
    header, *rows = lines
    assert header.split() == ["train", "stock", "calibrated", "rms_px", "pitch_deg", "nominal_deg", "in_tol", "attention"]
    assert [row.split()[0] for row in rows] == ["TWL-EXAMPLE-A", "TWL-EXAMPLE-B"]
    assert all(line == line.rstrip() for line in lines)
    starts = [header.index(c) for c in ("stock", "calibrated", "rms_px", "pitch_deg")]
    assert starts[0] == len("TWL-EXAMPLE-A") + 2  # the id column as wide as its widest cell, then two spaces
    for row in rows:  # every row's cells start under their header's
        assert [row[s - 2:s] for s in starts] == ["  "] * 4 and all(row[s] != " " for s in starts)
    a, b = rows
    assert a[starts[1]:].split()[:1] == ["yes"] and b[starts[1]:].split()[:1] == ["no"]
    assert b[starts[3]:].split()[:1] == ["-"]  # B's pitch not measured


def test_new_says_the_file_it_created_and_diff_reads_files_of_each_kind(fleet):
    r = fleet("new", "TWL-T7", "--stock", "mtr-m-train-twl")
    assert r.exit_code == 0 and r.stdout.strip() == f"created {fleet.root / 'trains' / 'TWL-T7.yaml'}"
    made = fleet.json("new", "TWL-T8", "--stock", "mtr-m-train-twl")
    assert made["ok"] and made["file"] == str(fleet.root / "trains" / "TWL-T8.yaml")
    assert made["train"]["train_id"] == "TWL-T8"
    stock = fleet.root / "rolling_stock" / "mtr-m-train-twl.yaml"
    target = fleet.root / "targets" / "checkerboard-9x6.yaml"
    other = fleet.root / "targets" / "checkerboard-11x8.yaml"
    assert fleet.json("diff", str(stock), str(stock))["differences"] == []
    got = fleet.json("diff", str(target), str(other))["differences"]
    assert {d["field"] for d in got} >= {"targetCols", "targetRows"}
    # by id, through the fleet: the two new trains differ in their id alone (and their writes)
    assert [d["field"] for d in fleet.json("diff", "TWL-T7", "TWL-T8")["differences"]] == ["train_id"]


def test_validate_names_a_case_duplicate_a_broken_file_and_a_stray_file_each_once(fleet):
    """One id, one file (ids compare case-blind, .yml too); a file that does not load is one error, not one
    per train that names it; a file that is no YAML is a warning; the tools' hidden lock files are neither."""
    trains, stock = fleet.root / "trains", fleet.root / "rolling_stock"
    (trains / "twl-example-a.yml").write_text((trains / "TWL-EXAMPLE-A.yaml").read_text())
    (trains / "notes.txt").write_text("bought 2026")
    (trains / ".TWL-EXAMPLE-A.yaml.lock").write_text("")
    (stock / "broken.yaml").write_text("stock_id: [")
    r = fleet("validate", "--json")
    out = json.loads(r.stdout)
    assert r.exit_code == 1 and out["ok"] is False
    assert out["checked"] == {"rolling_stock": 2, "trains": 3, "targets": 4, "lines": 1}
    assert [(e["file"], e["line"], e["message"]) for e in out["errors"]] == [
        (str(stock / "broken.yaml"), 2, "YAML syntax error: while parsing a flow node did not find expected node "
                                        "content"),
        (str(trains / "twl-example-a.yml"), None, "duplicate of TWL-EXAMPLE-A.yaml: one id, one file")]
    assert out["warnings"] == [{"file": str(trains / "notes.txt"), "line": None, "field": None,
                                "message": "not a .yaml file: ignored"}]


def _error(r) -> dict:
    """The one error a failed `--json` command reports."""
    errors = json.loads(r.stdout)["errors"]
    assert len(errors) == 1, errors
    return errors[0]


def test_history_holds_what_a_calibration_change_replaced_and_revert_keeps_it_all(fleet):
    """History grows by one for a camera or mounting change, not for a note; a revert of the second of two
    changes brings back the first's camera and mounting, keeps the older entry, and is stamped as a revert."""
    path = fleet.root / "trains" / "TWL-EXAMPLE-A.yaml"
    original = load_train(path).model
    fleet.json("set", "TWL-EXAMPLE-A", "description=a note")
    assert load_train(path).model.history == original.history  # no calibration changed
    fleet.json("set", "TWL-EXAMPLE-A", "mounting.height_above_rail_m=3.61")
    first = load_train(path).model
    assert len(first.history) == len(original.history) + 1 and first.history[-1].mounting == original.mounting
    fleet.json("set", "TWL-EXAMPLE-A", "camera.fx=2960.0", "camera.fy=2960.0")
    second = load_train(path).model
    assert len(second.history) == len(first.history) + 1
    assert (second.history[-1].camera, second.history[-1].mounting) == (first.camera, first.mounting)
    assert fleet("revert", "TWL-EXAMPLE-A").exit_code == 0
    back = load_train(path).model
    assert (back.camera, back.mounting) == (first.camera, first.mounting)
    assert back.history[:-1] == second.history[:-1]  # the older entries kept, in order
    assert (back.history[-1].camera, back.history[-1].mounting) == (second.camera, second.mounting)
    assert back.last_write.command.startswith("fleet revert TWL-EXAMPLE-A")


def test_errors_of_a_missing_train_or_a_taken_id_name_the_file(fleet):
    trains = fleet.root / "trains"
    r = fleet("set", "TWL-EXAMPL-A", "description=x", "--json")
    assert r.exit_code == 1 and _error(r)["file"] == str(trains / "TWL-EXAMPL-A.yaml")
    assert _error(r)["message"] == "no train 'TWL-EXAMPL-A' in this fleet (did you mean 'TWL-EXAMPLE-A'?)"
    r = fleet("set", "QQQ", "description=x", "--json")
    assert _error(r)["message"] == "no train 'QQQ' in this fleet (known: TWL-EXAMPLE-A, TWL-EXAMPLE-B)"
    for p in trains.glob("*.yaml"):
        p.unlink()
    assert _error(fleet("set", "QQQ", "description=x", "--json"))["message"] == "no train 'QQQ' in this fleet"
    fleet("new", "TWL-N1", "--stock", "mtr-m-train-twl")
    r = fleet("new", "TWL-N1", "--stock", "mtr-m-train-twl", "--json")
    assert r.exit_code == 1 and _error(r) == {"file": str(trains / "TWL-N1.yaml"), "line": None, "field": "train_id",
                                              "message": "'TWL-N1' already exists"}
    r = fleet("new", "TWL-N2", "--stock", "mtr-m-train-twl", "--nominal-pitch-deg", "95", "--json")
    assert r.exit_code == 1 and _error(r)["file"] == str(trains / "TWL-N2.yaml") and not (trains / "TWL-N2.yaml").exists()
    r = fleet("revert", "TWL-N1", "--json")
    assert _error(r) == {"file": str(trains / "TWL-N1.yaml"), "line": None, "field": "history",
                         "message": "is empty: nothing to revert to"}


def test_validate_names_each_broken_reference_of_a_train_at_its_line(fleet):
    path = fleet.root / "trains" / "TWL-EXAMPLE-A.yaml"
    text = path.read_text()
    text = text.replace('stock: "mtr-m-train-twl"', 'stock: "mtr-x"', 1)
    text = text.replace('target_stocks: ["mtr-m-train-twl"]', 'target_stocks:\n  - "mtr-m-train-twl"\n  - "mtr-m-train-tw"')
    text = text.replace('  target: "aprilgrid-6x6"', '  target: "nowhere-board"')
    path.write_text(text)
    lines = text.splitlines()
    at = lambda s: next(k for k, ln in enumerate(lines, 1) if ln.startswith(s))
    out = json.loads(fleet("validate", "--json").stdout)
    assert out["errors"] == [
        {"file": str(path), "line": at("stock:"), "field": "stock",
         "message": "names stock 'mtr-x', which is not in the fleet's rolling_stock/"},
        {"file": str(path), "line": at('  - "mtr-m-train-tw"'), "field": "target_stocks[1]",
         "message": "names stock 'mtr-m-train-tw', which is not in the fleet's rolling_stock/ (did you mean "
                    "'mtr-m-train-twl'?)"}]
    assert out["warnings"] == [{"file": str(path), "line": at('  target: "nowhere-board"'), "field": "camera.target",
                                "message": "'nowhere-board' is neither in targets/ nor an existing file"}]
    # a stock file that does not load is said once, not again for each train naming it
    (fleet.root / "rolling_stock" / "mtr-x.yaml").write_text("stock_id: [")
    out = json.loads(fleet("validate", "--json").stdout)
    assert [e["file"] for e in out["errors"]] == [str(fleet.root / "rolling_stock" / "mtr-x.yaml"), str(path)]
    assert out["errors"][1]["field"] == "target_stocks[1]"
