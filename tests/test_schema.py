"""The schema: validation when built, strict loading, writing that loads back."""

import dataclasses
import json

import numpy as np
import pytest

from calib.config.errors import ConfigErrors
from calib.config.fields import ModelInvalid, json_schema, load_model, to_plain, to_yaml
from calib.config.files import load_stock, load_target, load_train, parse_config_text, write_config
from calib.config.schema import (
    MIGRATIONS,
    Camera,
    Covariance,
    CharucoTarget,
    CheckerboardTarget,
    Mounting,
    RollingStock,
    Train,
)
from calib.config.strict_yaml import Scalar
from conftest import REPO, SHIPPED_FLEET
from test_broken_configs import GOOD_STOCK, GOOD_TRAIN, replace_line


def camera(**kw):
    base = dict(image_size=(1280, 720), fx=2950.0, fy=2951.0, cx=640.2, cy=355.1,
                dist=(-0.1, 0.3, 1e-4, -2e-4, 0.0), rms_px=0.04, views=24,
                covariance=Covariance(parameters=("fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2", "k3"),
                                      std=(0.9, 0.9, 0.7, 1.1, 0.01, 0.2, 1e-5, 1e-5, 1.0)))
    base.update(kw)
    return Camera(**base)


def covariance(**kw):
    return Covariance(**kw)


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
        camera(dist=(0.1, 0.2, 0.3), covariance=None)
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
    assert camera(dist=(0, 0, 0, 0, 0), covariance=None).dist == (0.0,) * 5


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
    p.write_text("schema_version: 5\nstock_id: s\nname: n\nwindow_height_m: 0.8\n")
    with pytest.raises(Exception, match=r"s.yaml:1: schema_version: is 5, newer than this tool reads \(4\)"):
        load_stock(p)


def test_a_version_1_stock_and_train_load_as_version_4_with_the_new_fields_at_their_defaults(tmp_path):
    p = tmp_path / "s.yaml"
    p.write_text("schema_version: 1\nstock_id: s\nname: \"n\"\nwindow_height_m: 0.8\n")
    st = load_stock(p).model
    assert st.schema_version == 4 and st.body_width_m is None and st.window_corner_radius_source == "typical"
    assert (st.window_height_tol_m, st.window_bottom_above_rail_tol_m, st.window_width_tol_m, st.window_pitch_tol_m,
            st.window_corner_radius_tol_m) == (0.01, 0.06, 0.02, 0.01, 0.02)
    t = tmp_path / "t.yaml"
    t.write_text("schema_version: 1\ntrain_id: t\nstock: s\ntarget_stocks: [s]\n")
    tr = load_train(t).model
    assert tr.schema_version == 4 and tr.mounting.covariance is None and tr.mounting.height_above_rail_std_m == 0.05 and tr.max_lateral_offset_m == 8.0
    m = tr.mounting
    assert (m.lateral_offset_m, m.lateral_offset_std_m, m.yaw_deg, m.yaw_std_deg) == (0.0, 0.03, 0.0, 0.2)


def test_migrations_run_on_older_files(tmp_path, monkeypatch):
    import calib.config.files as files

    def v1_to_v2(node):  # a hypothetical rename: window_h_m -> window_height_m
        node.items["window_height_m"] = node.items.pop("window_h_m")
        return node

    monkeypatch.setattr(files, "SCHEMA_VERSION", 4)
    monkeypatch.setitem(MIGRATIONS, "rolling_stock", {**MIGRATIONS["rolling_stock"], 3: v1_to_v2})
    p = tmp_path / "s.yaml"
    p.write_text("schema_version: 1\nstock_id: s\nname: n\nwindow_h_m: 0.8\n")
    node = parse_config_text(p.read_text(), str(p), "rolling_stock")
    assert node.items["schema_version"] == Scalar("4", False, 1)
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


# ------------------------------------------ each rule refused past its edge, accepted on it


def stock(**kw):
    base = dict(stock_id="s", name="n", window_height_m=0.75, window_width_m=1.0, window_pitch_m=1.5,
                window_corner_radius_m=0.1, windows_per_car=9, car_length_m=22.0)
    base.update(kw)
    return RollingStock(**base)


# (builder, valid keywords on the edge, keywords just past it, field, message); values are exact in binary
EDGES = {
    "corner radius >= 0": (stock, dict(window_corner_radius_m=0.0), dict(window_corner_radius_m=-0.01),
                           "window_corner_radius_m", "must be >= 0.0 and <= 0.5 m, got -0.01"),
    "corner radius <= 0.5": (stock, dict(window_height_m=1.5, window_width_m=1.5, window_pitch_m=2.0,
                                         window_corner_radius_m=0.5),
                             dict(window_height_m=1.5, window_width_m=1.5, window_pitch_m=2.0,
                                  window_corner_radius_m=0.51),
                             "window_corner_radius_m", "must be >= 0.0 and <= 0.5 m, got 0.51"),
    "corner radius <= half the height": (stock, dict(window_corner_radius_m=0.375), dict(window_corner_radius_m=0.38),
                                         "window_corner_radius_m",
                                         "must be at most half the window's width and height (0.375 m), got 0.38"),
    "corner radius <= half the width": (stock, dict(window_width_m=0.5, window_corner_radius_m=0.25),
                                        dict(window_width_m=0.5, window_corner_radius_m=0.26),
                                        "window_corner_radius_m",
                                        "must be at most half the window's width and height (0.25 m), got 0.26"),
    "pitch >= width": (stock, dict(window_width_m=1.25, window_pitch_m=1.25), dict(window_width_m=1.25, window_pitch_m=1.24),
                       "window_pitch_m", "must be at least window_width_m (1.25 m), got 1.24"),
    "windows fit in the car": (stock, dict(window_pitch_m=2.5, car_length_m=20.5), dict(window_pitch_m=2.5, car_length_m=20.0),
                               "window_pitch_m", "9 windows at 2.5 m spacing span 20.00 m, longer than car_length_m (20.0 m)"),
    "window height >= 0.2": (stock, dict(window_height_m=0.2), dict(window_height_m=0.1875),
                             "window_height_m", "must be >= 0.2 and <= 2.5 m, got 0.1875"),
    "window height <= 2.5": (stock, dict(window_height_m=2.5), dict(window_height_m=2.5625),
                             "window_height_m", "must be >= 0.2 and <= 2.5 m, got 2.5625"),
    "window width > 0.1": (stock, dict(window_width_m=0.125, window_corner_radius_m=0.0625),
                           dict(window_width_m=0.1, window_corner_radius_m=0.0),
                           "window_width_m", "must be > 0.1 and <= 3.0 m, got 0.1"),
    "windows per car >= 1": (stock, dict(windows_per_car=1), dict(windows_per_car=0),
                             "windows_per_car", "must be >= 1 and <= 40, got 0"),
    "covariance: one sigma per parameter": (
        covariance, dict(parameters=("fx", "cy"), std=(0.9, 1.1)), dict(parameters=("fx", "cy"), std=(0.9,)),
        "std", "must have one entry per parameter (2), got 1"),
    "covariance: one correlation per pair": (
        covariance, dict(parameters=("fx", "fy", "cy"), std=(1.0, 1.0, 1.0), correlation=(0.9, 0.1, 0.1)),
        dict(parameters=("fx", "fy", "cy"), std=(1.0, 1.0, 1.0), correlation=(0.9, 0.1)),
        "correlation", "must have 3 entries (3 parameters: those above the diagonal) or none, got 2"),
    "covariance: a correlation matrix": (
        covariance, dict(parameters=("fx", "fy", "cy"), std=(1.0, 1.0, 1.0), correlation=(0.9, 0.9, 0.62)),
        dict(parameters=("fx", "fy", "cy"), std=(1.0, 1.0, 1.0), correlation=(0.9, 0.9, 0.6)),
        "correlation", "is not a correlation matrix (not positive semi-definite): copy it whole or not at all"),
    "covariance: a parameter once": (
        covariance, dict(parameters=("fx", "fy"), std=(1.0, 1.0)), dict(parameters=("fx", "fx"), std=(1.0, 1.0)),
        "parameters", "lists a parameter twice: ['fx', 'fx']"),
    "camera covariance: its own distortion terms": (
        camera, dict(dist=(-0.1, 0.3, 0.0, 0.0), covariance=Covariance(parameters=("fx", "p2"), std=(1.0, 1e-4))),
        dict(dist=(-0.1, 0.3, 0.0, 0.0), covariance=Covariance(parameters=("fx", "k3"), std=(1.0, 1e-4))),
        "covariance.parameters", "k3: not parameters of these intrinsics (4 distortion coefficients; pitch and roll "
        "belong in mounting.covariance)"),
    "cx >= -0.5": (camera, dict(cx=-0.5), dict(cx=-0.5078125), "cx", "must lie inside the image (-0.5 to 1279.5 px), got -0.5078125"),
    "cx <= w - 0.5": (camera, dict(cx=1279.5), dict(cx=1279.5078125), "cx",
                      "must lie inside the image (-0.5 to 1279.5 px), got 1279.5078125"),
    "cy <= h - 0.5": (camera, dict(cy=719.5), dict(cy=719.5078125), "cy",
                      "must lie inside the image (-0.5 to 719.5 px), got 719.5078125"),
    "response gamma > 0.3": (camera, dict(response_gamma=0.3125), dict(response_gamma=0.3), "response_gamma",
                             "must be > 0.3 and <= 4.0, got 0.3"),
    "pitch |x| < 45": (Mounting, dict(nominal_pitch_deg=44.9375), dict(nominal_pitch_deg=-45.0), "nominal_pitch_deg",
                       "must be between -45.0 and 45.0 deg (exclusive), got -45.0"),
    "marker smaller than square": (CharucoTarget, dict(target_type="charuco", squaresX=5, squaresY=7, squareSize=0.04,
                                                       markerSize=0.03125, dictionary="DICT_5X5_100"),
                                   dict(target_type="charuco", squaresX=5, squaresY=7, squareSize=0.04, markerSize=0.04,
                                        dictionary="DICT_5X5_100"),
                                   "markerSize", "must be smaller than squareSize (0.04 m), got 0.04"),
    "checkerboard not square": (CheckerboardTarget, dict(target_type="checkerboard", targetCols=7, targetRows=6,
                                                         rowSpacingMeters=0.1, colSpacingMeters=0.1),
                                dict(target_type="checkerboard", targetCols=6, targetRows=6, rowSpacingMeters=0.1,
                                     colSpacingMeters=0.1),
                                "targetRows", "equals targetCols"),
}


@pytest.mark.parametrize("name", sorted(EDGES))
def test_each_rule_accepts_its_edge_and_refuses_past_it(name):
    build, valid, invalid, field, message = EDGES[name]
    build(**valid)  # must not raise
    with pytest.raises(ModelInvalid) as exc:
        build(**invalid)
    assert len(exc.value.problems) == 1, exc.value.problems
    got_field, got_message = exc.value.problems[0]
    assert got_field == field
    assert got_message.startswith(message), got_message


@pytest.mark.xfail(strict=True, raises=(AssertionError, pytest.fail.Exception), reason="RollingStock.check compares the corner radius with the window's height "
                   "only when window_width_m is set too")
def test_a_corner_radius_is_checked_against_the_height_without_a_width():
    with pytest.raises(ModelInvalid, match="window_corner_radius_m"):
        stock(window_width_m=None, window_pitch_m=None, window_corner_radius_m=0.45)


# ------------------------------------------ the same rules through `fleet validate` on files

STD_BLOCK = "  std:\n    fx: 0.9\n    fy: 0.8\n    cx: 0.7\n    cy: 1.1\n    dist: [{}]\n"


def _with_std(train_text, n):
    """The example train at version 3 with a camera.std block whose dist has ``n`` entries (its dist has 5)."""
    at = train_text.index("  target:")
    text = train_text[:at] + STD_BLOCK.format(", ".join(["0.01"] * n)) + train_text[at:]
    return text.replace("schema_version: 4", "schema_version: 3")


def test_a_version_3_std_of_null_is_no_covariance(tmp_path):
    from calib.config.files import load_train

    path = tmp_path / "TWL-EXAMPLE-A.yaml"
    at = GOOD_TRAIN.index("  target:")
    path.write_text((GOOD_TRAIN[:at] + "  std: null\n" + GOOD_TRAIN[at:]).replace("schema_version: 4", "schema_version: 3"))
    assert load_train(path).model.camera.covariance is None


def test_a_version_3_std_block_becomes_an_uncorrelated_covariance(tmp_path):
    from calib.config.files import load_train

    path = tmp_path / "TWL-EXAMPLE-A.yaml"
    path.write_text(_with_std(GOOD_TRAIN, 5))
    cam = load_train(path).model.camera
    assert cam.covariance.parameters == ("fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2", "k3")
    assert cam.covariance.std == (0.9, 0.8, 0.7, 1.1, 0.01, 0.01, 0.01, 0.01, 0.01)
    np.testing.assert_array_equal(cam.covariance.correlation_matrix, np.eye(9))


# name -> (file, valid text on the edge, text past it, field, message); the example stock's window is
# 0.793 m high and 1.2 m wide
FILE_EDGES = {
    "corner radius range": ("rolling_stock/mtr-m-train-twl.yaml",
                            replace_line(GOOD_STOCK, "window_corner_radius_m", "window_corner_radius_m: 0.0"),
                            replace_line(GOOD_STOCK, "window_corner_radius_m", "window_corner_radius_m: -0.01"),
                            "window_corner_radius_m", "must be >= 0.0 and <= 0.5 m, got -0.01"),
    "corner radius at most half the height": (
        "rolling_stock/mtr-m-train-twl.yaml",
        replace_line(GOOD_STOCK, "window_corner_radius_m", "window_corner_radius_m: 0.39"),
        replace_line(GOOD_STOCK, "window_corner_radius_m", "window_corner_radius_m: 0.4"),
        "window_corner_radius_m", "must be at most half the window's width and height (0.3965 m), got 0.4"),
    "pitch at least the width": ("rolling_stock/mtr-m-train-twl.yaml",
                                 replace_line(GOOD_STOCK, "window_pitch_m", "window_pitch_m: 1.2"),
                                 replace_line(GOOD_STOCK, "window_pitch_m", "window_pitch_m: 1.19"),
                                 "window_pitch_m", "must be at least window_width_m (1.2 m), got 1.19"),
    "version 3 std beyond the distortion": ("trains/TWL-EXAMPLE-A.yaml", _with_std(GOOD_TRAIN, 5), _with_std(GOOD_TRAIN, 6),
                                            "camera.covariance.parameters", "k4: not parameters of these intrinsics "
                                            "(5 distortion coefficients; pitch and roll belong in mounting.covariance)"),
}


@pytest.mark.parametrize("name", sorted(FILE_EDGES))
def test_fleet_validate_refuses_a_file_past_the_edge_and_accepts_it_on_it(name, fleet):
    rel, valid, invalid, field, message = FILE_EDGES[name]
    path = fleet.root / rel
    path.write_text(valid)
    r = fleet("validate")
    assert r.exit_code == 0, r.stdout + r.stderr
    path.write_text(invalid)
    r = fleet("validate")
    assert r.exit_code == 1, r.stdout + r.stderr
    (line,) = [ln for ln in r.stderr.splitlines() if ln.startswith("error:")]
    assert line.startswith(f"error: {path}:") and line.endswith(f": {field}: {message}"), line


def test_the_camera_block_is_the_geometrys_camera_field_by_field():
    cam = camera(fx=2950.0, fy=2962.0, cx=652.3, cy=349.8, dist=(-0.1, 0.3, 1e-4, -2e-4, 0.01), covariance=None)
    m = cam.camera_model()
    assert (m.image_size_px, m.fx, m.fy, m.cx, m.cy, m.dist) == ((1280, 720), 2950.0, 2962.0, 652.3, 349.8,
                                                                  (-0.1, 0.3, 1e-4, -2e-4, 0.01))


@pytest.mark.parametrize("given, field", [(dict(pitch_deg=8.0), "roll_deg"), (dict(roll_deg=0.2), "pitch_deg")])
def test_pitch_and_roll_alone_name_the_missing_one(given, field):
    with pytest.raises(ModelInvalid) as exc:
        Mounting(**given)
    assert exc.value.problems == [(field, "pitch_deg and roll_deg are measured together: set both or neither")]
    Mounting(pitch_deg=8.0, roll_deg=0.2)
    Mounting()


def test_a_window_span_needs_both_the_pitch_and_the_car_length():
    # windows 9 x 2.5 m would not fit a 20 m car, but without a car length there is nothing to check
    stock(window_pitch_m=2.5, car_length_m=None)


def test_a_square_checkerboard_is_refused_with_the_whole_reason():
    with pytest.raises(ModelInvalid) as exc:
        CheckerboardTarget(target_type="checkerboard", targetCols=6, targetRows=6, rowSpacingMeters=0.1,
                           colSpacingMeters=0.1)
    assert exc.value.problems == [("targetRows", "equals targetCols: a square grid of corners has no defined "
                                                 "orientation; use a board with an odd/even pair of counts")]


def test_the_version_and_id_field_builders():
    """Called here, not only while the schema's classes are built at import."""
    from dataclasses import MISSING

    from calib.config.fields import Spec
    from calib.config.schema import SCHEMA_VERSION, _id_field, _version_field

    v = _version_field()
    assert v.metadata["spec"] == Spec(help="file format version", ge=1) and v.default == SCHEMA_VERSION
    i = _id_field("the train's id")
    assert i.metadata["spec"] == Spec(help="the train's id", pattern=r"[A-Za-z0-9][A-Za-z0-9_.-]{0,63}",
                                      pattern_help="must be 1-64 letters, digits, '_', '-' or '.', starting with a "
                                                   "letter or digit")
    assert i.default is MISSING


def test_the_version_and_id_fields():
    assert train().schema_version >= 1
    with pytest.raises(ModelInvalid, match="schema_version"):
        train(schema_version=0)
    with pytest.raises(ModelInvalid, match="train_id"):
        train(train_id="has space")
    schema = json_schema(Train)
    assert "file format version" in json.dumps(schema["properties"]["schema_version"])
    assert schema["properties"]["train_id"].get("pattern")
