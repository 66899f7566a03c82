"""The schema: validation when built, strict loading, writing that loads back."""

import dataclasses

import pytest

from calib.config.errors import ConfigErrors
from calib.config.fields import ModelInvalid, json_schema, load_model, to_plain, to_yaml
from calib.config.files import load_stock, load_target, load_train, parse_config_text, write_config
from calib.config.schema import (
    MIGRATIONS,
    Camera,
    CameraStd,
    CharucoTarget,
    CheckerboardTarget,
    Mounting,
    RollingStock,
    Train,
)
from calib.config.strict_yaml import Scalar
from conftest import REPO, SHIPPED_FLEET


def camera(**kw):
    base = dict(image_size=(1280, 720), fx=2950.0, fy=2951.0, cx=640.2, cy=355.1,
                dist=(-0.1, 0.3, 1e-4, -2e-4, 0.0), rms_px=0.04, views=24,
                std=CameraStd(fx=0.9, fy=0.9, cx=0.7, cy=1.1, dist=(0.01, 0.2, 1e-5, 1e-5, 1.0)))
    base.update(kw)
    return Camera(**base)


def train(**kw):
    base = dict(train_id="T1", stock="s1", target_stocks=("s1",), camera=camera(),
                mounting=Mounting(pitch_deg=8.1, roll_deg=-0.2))
    base.update(kw)
    return Train(**base)


def test_models_validate_when_built_in_code():
    with pytest.raises(ModelInvalid) as exc:
        RollingStock(stock_id="s", name="n", window_height_m=3.0)
    assert exc.value.problems == [("window_height_m", "must be >= 0.2 and <= 2.5 m, got 3.0")]
    with pytest.raises(ModelInvalid, match=r"fx: must be > 0.0 px, got -1.0"):
        camera(fx=-1.0)
    with pytest.raises(ModelInvalid, match=r"dist: must have 0 or 4 or 5 or 8 or 12 items, got 3"):
        camera(dist=(0.1, 0.2, 0.3), std=None)
    with pytest.raises(ModelInvalid, match=r"cx: must lie inside the image"):
        camera(cx=1500.0)
    with pytest.raises(ModelInvalid, match=r"image_size\[1\]: must be > 0"):
        camera(image_size=(1280, 0))
    with pytest.raises(ModelInvalid, match=r"nominal_pitch_deg: must be between -45.0 and 45.0 deg"):
        Mounting(nominal_pitch_deg=50.0)
    with pytest.raises(ModelInvalid, match="pitch_deg and roll_deg are measured together"):
        Mounting(pitch_deg=8.0)
    with pytest.raises(ModelInvalid, match="markerSize: must be smaller than squareSize"):
        CharucoTarget(target_type="charuco", squaresX=5, squaresY=7, squareSize=0.04, markerSize=0.05,
                      dictionary="DICT_5X5_100")
    with pytest.raises(ModelInvalid, match="target_stocks: lists a stock twice"):
        train(target_stocks=("s1", "s1"))


def test_ints_given_for_floats_become_floats():
    m = Mounting(nominal_pitch_deg=8)
    assert isinstance(m.nominal_pitch_deg, float)
    assert camera(dist=(0, 0, 0, 0, 0), std=None).dist == (0.0,) * 5


@pytest.mark.parametrize("model", [
    train(),
    train(camera=None, mounting=Mounting()),
    RollingStock(stock_id="s", name="n ¬ \"quoted\" \\ and: colon # hash", window_height_m=0.793,
                 window_width_m=1.0, window_pitch_m=1.5, car_length_m=22.0, source="x"),
    CheckerboardTarget(target_type="checkerboard", targetCols=9, targetRows=6, rowSpacingMeters=0.1,
                       colSpacingMeters=0.1),
])
def test_written_yaml_loads_back_to_the_same_model(model, tmp_path):
    kind = {Train: "train", RollingStock: "rolling_stock"}.get(type(model), "target")
    text = to_yaml(model, header="test")
    back, present, _ = load_model(type(model), parse_config_text(text, "x.yaml", kind), "x.yaml")
    assert back == model
    assert "schema_version" in present


def test_write_config_is_atomic_and_stamps_last_write(tmp_path):
    path = tmp_path / "T1.yaml"
    written = write_config(path, train(), "fleet test")
    assert written.last_write.command == "fleet test"
    assert load_train(path).model == written
    assert not [p for p in tmp_path.iterdir() if p.name != "T1.yaml"]  # no temp file left


def test_failed_write_leaves_the_old_file(tmp_path, monkeypatch):
    import calib.config.atomic as atomic

    path = tmp_path / "T1.yaml"
    write_config(path, train(), "first")
    before = path.read_bytes()

    def boom(src, dst):
        raise OSError("disk full")

    monkeypatch.setattr(atomic.os, "replace", boom)
    with pytest.raises(OSError):
        write_config(path, train(description="second"), "second")
    assert path.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["T1.yaml"]


def test_intrinsics_id_follows_the_intrinsics_only():
    a = camera()
    assert a.intrinsics_id == camera(rms_px=9.0, views=3).intrinsics_id
    assert a.intrinsics_id != camera(cy=356.1).intrinsics_id
    t = train(mounting=Mounting(pitch_deg=8.0, roll_deg=0.0, intrinsics_id=a.intrinsics_id))
    assert t.pitch_matches_intrinsics is True
    assert dataclasses.replace(t, camera=camera(cy=356.1)).pitch_matches_intrinsics is False


def test_shipped_files_load():
    for p in (SHIPPED_FLEET / "trains").glob("*.yaml"):
        load_train(p)
    for p in (SHIPPED_FLEET / "rolling_stock").glob("*.yaml"):
        assert load_stock(p).model.window_height_m > 0
    assert {load_target(p).model.target_type for p in (SHIPPED_FLEET / "targets").glob("*.yaml")} == {
        "aprilgrid", "checkerboard", "charuco"}


def test_a_plain_kalibr_target_file_loads(tmp_path):
    # exactly what Kalibr's docs show: no schema_version, no tagBorderBits
    p = tmp_path / "april_6x6.yaml"
    p.write_text("target_type: 'aprilgrid' #gridtype\ntagCols: 6               #number of apriltags\n"
                 "tagRows: 6               #number of apriltags\ntagSize: 0.088           #size of apriltag, edge to edge [m]\n"
                 "tagSpacing: 0.3          #ratio of space between tags to tagSize\n")
    t = load_target(p).model
    assert (t.tagCols, t.tagSize, t.tagBorderBits) == (6, 0.088, 2)


def test_newer_schema_version_is_refused(tmp_path):
    p = tmp_path / "s.yaml"
    p.write_text("schema_version: 2\nstock_id: s\nname: n\nwindow_height_m: 0.8\n")
    with pytest.raises(Exception, match=r"s.yaml:1: schema_version: is 2, newer than this tool reads \(1\)"):
        load_stock(p)


def test_migrations_run_on_older_files(tmp_path, monkeypatch):
    import calib.config.files as files

    def v1_to_v2(node):  # a hypothetical rename: window_h_m -> window_height_m
        node.items["window_height_m"] = node.items.pop("window_h_m")
        return node

    monkeypatch.setattr(files, "SCHEMA_VERSION", 2)
    monkeypatch.setitem(MIGRATIONS, "rolling_stock", {1: v1_to_v2})
    p = tmp_path / "s.yaml"
    p.write_text("schema_version: 1\nstock_id: s\nname: n\nwindow_h_m: 0.8\n")
    node = parse_config_text(p.read_text(), str(p), "rolling_stock")
    assert node.items["schema_version"] == Scalar("2", False, 1)
    assert node.items["window_height_m"].text == "0.8"


def test_all_problems_of_a_file_are_collected(tmp_path):
    p = tmp_path / "s.yaml"
    p.write_text("stock_id: s\nname: x\nwindows_per_car: 2.5\ncolour: red\n")
    with pytest.raises(ConfigErrors) as exc:
        load_stock(p)
    assert {(e.field, e.line) for e in exc.value.errors} == {
        ("colour", 4), ("windows_per_car", 3), ("window_height_m", 1)}
    assert "(and 2 more problems)" in str(exc.value)


def test_json_schema_describes_every_field():
    js = json_schema(Train)
    assert js["additionalProperties"] is False
    assert set(js["required"]) == {"train_id", "stock", "target_stocks"}
    cam = js["properties"]["camera"]
    assert cam["properties"]["fx"]["exclusiveMinimum"] == 0.0
    assert "[px]" in cam["properties"]["fx"]["description"]
    assert js["properties"]["mounting"]["properties"]["nominal_pitch_deg"]["default"] == 8.0


def test_reference_doc_is_generated_from_the_schema():
    """docs/configuration-reference.md must be what `fleet schema --markdown` prints."""
    from calib.fleet_cli import app
    from conftest import run_cli

    r = run_cli(app, "fleet", ["schema", "--markdown"])
    assert r.exit_code == 0
    doc = (REPO / "docs" / "configuration-reference.md").read_text()
    assert r.stdout == doc, "regenerate with: make docs"


def test_plain_data_has_yaml_structure():
    p = to_plain(train(description=None))
    assert list(p)[:4] == ["schema_version", "train_id", "stock", "target_stocks"]
    assert p["camera"]["image_size"] == [1280, 720] and "description" not in p
