"""`calib intrinsics`, `detect`, `check-pitch`, `check-telephoto` on rendered sessions with known truth."""

import json

import cv2
import numpy as np
import pytest
from conftest import SHIPPED_FLEET, run_cli, snapshot

from calib.cli import app
from calib.config.files import load_target, load_train
from sim.calibration import write_session
from sim.rig import default_rig

RIG = default_rig()
APRIL = SHIPPED_FLEET / "targets" / "aprilgrid-6x6.yaml"


@pytest.fixture(scope="module")
def sessions(tmp_path_factory):
    root = tmp_path_factory.mktemp("sessions")
    t = load_target(APRIL).model
    intr = write_session(root / "intrinsics", RIG, t, "intrinsics", 14, np.random.default_rng(1), bad_views=2, ss=2)
    write_session(root / "plumb", RIG, t, "plumb", 4, np.random.default_rng(2), ss=2)
    bad = [r["file"] for r in intr if r["defects"] and r["defects"] != ["motion_blur"] and r["defects"] != ["defocus"]]
    return root, bad


@pytest.fixture
def train(fleet):
    r = fleet("new", "TWL-T9", "--stock", "mtr-m-train-twl", "--height-above-rail-m", "3.5")
    assert r.exit_code == 0
    return fleet.root / "trains" / "TWL-T9.yaml"


def calib_cli(*args):
    return run_cli(app, "calib", [str(a) for a in args])


def test_intrinsics_recovers_truth_and_rejects_corrupt_views(sessions, train, fleet):
    root, bad = sessions
    r = calib_cli("intrinsics", root / "intrinsics", "--target", APRIL, "--train-config", train,
                  "--lens-mm", "13.16", "--pixel-um", "4.46", "--json")
    assert r.exit_code == 0, r.stderr
    out = json.loads(r.stdout)
    for key in ("camera", "std", "rms_px", "views_used", "views_rejected", "coverage"):
        assert key in out
    c, s = out["camera"], out["std"]
    assert abs(c["fx"] / RIG.camera.fx - 1) < 1e-3 and abs(c["fy"] / RIG.camera.fy - 1) < 1e-3
    assert abs(c["cx"] - RIG.camera.cx) < 2.0 and abs(c["cy"] - RIG.camera.cy) < 2.0
    assert abs(c["fx"] - RIG.camera.fx) < 4 * s["fx"]  # the reported uncertainty is honest
    rejected = {p["view"].split("/")[-1] for p in out["views_rejected"]}
    assert set(bad) <= rejected, (bad, out["views_rejected"])
    assert out["rms_px"] < 0.1
    t = load_train(train).model
    assert t.camera.fx == c["fx"] and t.camera.covariance.sigma("fx") == s["fx"] and t.camera.target == "aprilgrid-6x6"
    assert t.history and t.history[-1].camera is None  # the previous (uncalibrated) state is kept
    assert out["intrinsics_id"] == t.camera.intrinsics_id


def test_check_pitch_measures_and_writes(sessions, train):
    root, _ = sessions
    r = calib_cli("intrinsics", root / "intrinsics", "--target", APRIL, "--train-config", train, "--model", "k1k2")
    assert r.exit_code == 0, r.stderr
    r = calib_cli("check-pitch", root / "plumb", "--target", APRIL, "--train-config", train, "--board", "plumb",
                  "--write", "--json")
    assert r.exit_code == 0, r.stderr
    out = json.loads(r.stdout)
    assert abs(out["pitch_deg"] - RIG.pitch_deg) < 0.1 and abs(out["roll_deg"]) < 0.1
    assert out["within_tolerance"] is True and out["pitch_std_deg"] > 0
    t = load_train(train).model
    assert t.mounting.pitch_deg == pytest.approx(out["pitch_deg"], abs=1e-4)
    assert t.mounting.intrinsics_id == t.camera.intrinsics_id and t.mounting.method == "plumb"
    # the joint covariance: the camera's intrinsics and the pitch measured with them, cy and pitch correlated
    cov = t.mounting.covariance
    assert cov.parameters == t.camera.covariance.parameters + ("pitch_deg", "roll_deg")
    assert cov.sigma("pitch_deg") == pytest.approx(out["pitch_std_deg"], rel=1e-4)
    assert cov.std[:4] == pytest.approx(t.camera.covariance.std[:4], rel=1e-4)
    p = cov.parameters
    assert cov.correlation_matrix[p.index("cy"), p.index("pitch_deg")] > 0.5


def test_check_pitch_adds_its_part_to_the_report(sessions, train, tmp_path):
    root, _ = sessions
    rep = tmp_path / "rep"
    assert calib_cli("intrinsics", root / "intrinsics", "--target", APRIL, "--train-config", train, "--model", "k1k2",
                     "--report", rep).exit_code == 0
    r = calib_cli("check-pitch", root / "plumb", "--target", APRIL, "--train-config", train, "--board", "plumb",
                  "--report", rep, "--json")
    assert r.exit_code == 0, r.stderr
    out = json.loads(r.stdout)
    assert {"pitch.png", "pitch.json", "index.html"} <= {p.name for p in rep.iterdir()}
    page = (rep / "index.html").read_text()
    assert page.count('src="data:image/png;base64,') == 5 and "Verdict: within tolerance" in page
    assert page.index("Intrinsics (") < page.index("Pitch and roll (")  # both parts, in order
    assert f"{out['pitch_deg']:.4f} +- {out['pitch_std_deg']:.4f} deg" in page
    assert "correlation of cy with the pitch" in page


def test_check_pitch_out_of_tolerance_exits_3_and_still_records(sessions, train, fleet):
    root, _ = sessions
    assert calib_cli("intrinsics", root / "intrinsics", "--target", APRIL, "--train-config", train,
                     "--model", "k1k2").exit_code == 0
    assert fleet("set", "TWL-T9", "mounting.nominal_pitch_deg=5.0").exit_code == 0
    r = calib_cli("check-pitch", root / "plumb", "--target", APRIL, "--train-config", train, "--board", "plumb", "--write")
    assert r.exit_code == 3 and "OUT OF TOLERANCE" in r.stdout
    assert load_train(train).model.mounting.pitch_deg is not None
    rows = {x["train_id"]: x for x in fleet.json("list", "--out-of-tolerance")["trains"]}
    assert "TWL-T9" in rows


def test_check_pitch_needs_a_calibration(sessions, train):
    root, _ = sessions
    before = train.read_bytes()
    r = calib_cli("check-pitch", root / "plumb", "--target", APRIL, "--train-config", train, "--board", "plumb", "--write")
    assert r.exit_code == 1 and r.stderr.count("\n") == 1
    assert "has no camera calibration yet: run `calib intrinsics` first" in r.stderr
    assert train.read_bytes() == before


def test_check_telephoto_fails_at_long_range_and_passes_near(fleet):
    a = fleet.root / "trains" / "TWL-EXAMPLE-A.yaml"
    r = calib_cli("check-telephoto", "--train-config", a, "--json")
    assert r.exit_code == 3
    out = json.loads(r.stdout)
    assert out["within_tolerance"] is False and 0.01 < out["max_abs_rel_error"] < 0.1
    r = calib_cli("check-telephoto", "--train-config", a, "--min-range-m", "15", "--max-range-m", "20", "--json")
    near = json.loads(r.stdout)
    assert near["max_abs_error_m"] < out["max_abs_error_m"]


def test_bad_inputs_exit_1_with_one_line_and_write_nothing(tmp_path, train, fleet):
    before = snapshot(fleet.root)
    r = calib_cli("intrinsics", tmp_path / "empty_dir_missing", "--target", APRIL, "--train-config", train)
    assert r.exit_code == 1 and r.stderr.startswith("error: ")
    (tmp_path / "junk.png").write_bytes(b"not a png")
    r = calib_cli("intrinsics", tmp_path / "junk.png", "--target", APRIL, "--train-config", train)
    assert r.exit_code == 1 and "nothing to calibrate with" in r.stderr and r.stderr.count("\n") == 1
    r = calib_cli("intrinsics", tmp_path / "junk.png", "--target", APRIL)
    assert r.exit_code == 1 and "give exactly one of --train-config" in r.stderr
    assert snapshot(fleet.root) == before


def test_squares_for_inner_corners_is_explained(tmp_path):
    from sim.calibration import BoardTexture, render_board_view, session_views

    good = load_target(SHIPPED_FLEET / "targets" / "checkerboard-9x6.yaml").model
    tex = BoardTexture(good)
    view = session_views(RIG, tex.geometry, "plumb", 1, np.random.default_rng(0))[0]
    img, _ = render_board_view(RIG, view, tex, np.random.default_rng(0), ss=1)
    cv2.imwrite(str(tmp_path / "v.png"), img)
    wrong = tmp_path / "squares.yaml"
    wrong.write_text((SHIPPED_FLEET / "targets" / "checkerboard-9x6.yaml").read_text()
                     .replace("targetCols: 9", "targetCols: 10").replace("targetRows: 6", "targetRows: 7"))
    r = calib_cli("intrinsics", tmp_path / "v.png", "--target", wrong, "--out", tmp_path / "cam.yaml")
    assert r.exit_code == 1 and "count INNER corners" in r.stderr
    assert not (tmp_path / "cam.yaml").exists()


def test_detect_reads_16_bit_and_colour(sessions, tmp_path):
    root, _ = sessions
    img = cv2.imread(str(root / "plumb" / "view_000.png"), cv2.IMREAD_UNCHANGED)
    cv2.imwrite(str(tmp_path / "a16.png"), img.astype(np.uint16) * 257)
    cv2.imwrite(str(tmp_path / "b.jpg"), cv2.cvtColor(img, cv2.COLOR_GRAY2BGR), [cv2.IMWRITE_JPEG_QUALITY, 95])
    r = calib_cli("detect", tmp_path / "a16.png", tmp_path / "b.jpg", root / "plumb" / "view_000.png",
                  "--target", APRIL, "--overlay", tmp_path / "ov", "--json")
    assert r.exit_code == 0, r.stderr
    rows = json.loads(r.stdout)["images"]
    counts = [x["corners"] for x in rows]
    assert counts[0] == counts[2] >= 20 and abs(counts[1] - counts[2]) <= 8
    assert rows[0]["tags"] >= 5 and rows[0]["size"] == [1280, 720]
    assert len(list((tmp_path / "ov").glob("*.png"))) == 3


@pytest.mark.parametrize("fmt", ["opencv", "ros", "kalibr"])
def test_export_import_round_trip(fleet, tmp_path, fmt):
    a = fleet.root / "trains" / "TWL-EXAMPLE-A.yaml"
    b = fleet.root / "trains" / "TWL-EXAMPLE-B.yaml"
    out = tmp_path / f"cam_{fmt}.yaml"
    r = calib_cli("export", "--train-config", a, "--format", fmt, "--out", out)
    assert r.exit_code == 0, r.stderr
    r = calib_cli("import", out, "--train-config", b, "--json")
    assert r.exit_code == 0, r.stderr
    assert json.loads(r.stdout)["format"] == fmt
    ca, cb = load_train(a).model.camera, load_train(b).model.camera
    assert ca.intrinsics_id == cb.intrinsics_id  # the same numbers, bit for bit
    assert fleet.json("validate")["warnings"] == []


def test_kalibr_export_refuses_k3(fleet, tmp_path):
    assert fleet("set", "TWL-EXAMPLE-A", "camera.dist=[-0.08, 0.2, 0, 0, 0.5]").exit_code == 0
    r = calib_cli("export", "--train-config", fleet.root / "trains" / "TWL-EXAMPLE-A.yaml", "--format", "kalibr",
                  "--out", tmp_path / "k.yaml")
    assert r.exit_code == 1 and "radtan model has k1 k2 p1 p2 only" in r.stderr and not (tmp_path / "k.yaml").exists()


def test_import_rejects_foreign_files(fleet, tmp_path):
    p = tmp_path / "x.yaml"
    p.write_text("hello: world\n")
    before = snapshot(fleet.root)
    r = calib_cli("import", p, "--train-config", fleet.root / "trains" / "TWL-EXAMPLE-B.yaml")
    assert r.exit_code == 1 and "not an OpenCV, ROS camera_info or Kalibr camchain file" in r.stderr
    assert snapshot(fleet.root) == before


def test_intrinsics_report_export_and_video_input(sessions, tmp_path):
    root, _ = sessions
    frames = sorted((root / "intrinsics").glob("view_*.png"))
    vw = cv2.VideoWriter(str(tmp_path / "s.avi"), cv2.VideoWriter_fourcc(*"FFV1"), 5, (1280, 720), isColor=False)
    assert vw.isOpened()
    for f in frames:
        vw.write(cv2.imread(str(f), cv2.IMREAD_GRAYSCALE))
    vw.release()
    r = calib_cli("intrinsics", tmp_path / "s.avi", "--target", APRIL, "--out", tmp_path / "cam.yaml", "--every", "1",
                  "--report", tmp_path / "rep", "--export", "ros", "--export", "opencv", "--export-dir", tmp_path, "--json")
    assert r.exit_code == 0, r.stderr
    out = json.loads(r.stdout)
    assert all(v.startswith(str(tmp_path / "s.avi") + "#") for v in out["views_used"])
    rep = tmp_path / "rep"
    assert {p.name for p in rep.iterdir()} == {"coverage.png", "residuals.png", "residual_distribution.png",
                                               "uncertainty.png", "views.csv", "intrinsics.json", "index.html"}
    page = (rep / "index.html").read_text()
    assert page.count('src="data:image/png;base64,') == 4  # the pictures inside the page: nothing to fetch
    assert "http" not in page.replace("<!DOCTYPE html>", "") and "Verdict:" in page
    assert f"{out['camera']['fx']:.3f} +- {out['std']['fx']:.3f} px" in page
    assert (tmp_path / "camera_ros.yaml").exists() and (tmp_path / "camera_opencv.yaml").exists()
    assert "fx:" in (tmp_path / "cam.yaml").read_text()


def test_too_few_and_degenerate_views_are_refused(tmp_path):
    from sim.calibration import BoardPose, BoardTexture, CalibView, render_board_view

    t = load_target(APRIL).model
    tex = BoardTexture(t)
    c = np.array([tex.geometry.size_m[0] / 2, tex.geometry.size_m[1] / 2, 0.0])
    for i, (x, y, z) in enumerate([(-0.2, -0.1, 3.0), (0.2, 0.1, 3.5), (0.0, 0.0, 4.0), (-0.1, 0.1, 3.2), (0.15, -0.1, 2.8)]):
        view = CalibView(BoardPose(np.eye(3), np.array([x, y, z]) - c))  # all fronto-parallel
        img, _ = render_board_view(RIG, view, tex, np.random.default_rng(i), ss=1)
        cv2.imwrite(str(tmp_path / f"f{i}.png"), img)
    r = calib_cli("intrinsics", tmp_path, "--target", APRIL, "--out", tmp_path / "cam.yaml")
    assert r.exit_code == 1 and "degenerate session: every board faces the camera" in r.stderr
    r = calib_cli("intrinsics", tmp_path / "f0.png", tmp_path / "f1.png", "--target", APRIL, "--out", tmp_path / "cam.yaml")
    assert r.exit_code == 1 and "need at least 4 usable views, got 2" in r.stderr
    assert not (tmp_path / "cam.yaml").exists()


def test_level_board_gives_the_pitch_too(tmp_path):
    from calib.captures import detect_views, gather_captures
    from calib.config.schema import CheckerboardTarget
    from calib.pitch import measure_pitch

    mat = CheckerboardTarget(target_type="checkerboard", targetCols=7, targetRows=4, rowSpacingMeters=0.3,
                             colSpacingMeters=0.3)
    write_session(tmp_path, RIG, mat, "level", 4, np.random.default_rng(3), ss=2)
    views, skipped, _, _, _ = detect_views(gather_captures([str(tmp_path)]), mat)
    assert len(views) >= 3, skipped
    res = measure_pitch(views, RIG.camera, "level")
    assert abs(res.pitch_deg - RIG.pitch_deg) < 0.05 and abs(res.roll_deg - RIG.roll_deg) < 0.05
    assert abs(res.pitch_deg - RIG.pitch_deg) < 4 * res.pitch_std_deg + 0.005


def test_own_camera_file_imports(sessions, tmp_path, train):
    root, _ = sessions
    r = calib_cli("intrinsics", root / "intrinsics", "--target", APRIL, "--out", tmp_path / "cam.yaml", "--model", "k1k2")
    assert r.exit_code == 0, r.stderr
    r = calib_cli("import", tmp_path / "cam.yaml", "--train-config", train, "--json")
    assert r.exit_code == 0 and json.loads(r.stdout)["format"] == "camera"
    assert load_train(train).model.camera.fx > 0
