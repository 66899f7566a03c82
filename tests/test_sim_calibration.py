"""Rendered calibration captures agree with their own truth, as OpenCV measures them."""

import cv2
import numpy as np
import pytest

from calib.config.files import load_target
from calib.level import R_level_cam
from calib.targets import APRILTAG_DICTIONARY, charuco_board, target_geometry
from conftest import SHIPPED_FLEET
from sim.calibration import BoardTexture, CalibView, Defects, render_board_view, session_views
from sim.rig import default_rig

RIG = default_rig()
CRIT = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_COUNT, 100, 1e-4)


def target(name):
    return load_target(SHIPPED_FLEET / "targets" / f"{name}.yaml").model


def detect_checkerboard(img, t):
    ok, c = cv2.findChessboardCorners(img, (t.targetCols, t.targetRows), flags=cv2.CALIB_CB_ADAPTIVE_THRESH)
    if not ok:
        return None, None
    return cv2.cornerSubPix(img, c, (9, 9), (-1, -1), CRIT).reshape(-1, 2), None


def matched_errors(found, truth):
    """Detected corners (unordered) minus the nearest true visible corner."""
    q = truth["q_px"][truth["visible"]]
    d = np.linalg.norm(found[:, None] - q[None], axis=-1)
    assert d.min(axis=1).max() < 1.0  # every detection is at a true corner
    return found - q[d.argmin(axis=1)]


def rms(e):
    return float(np.sqrt((np.asarray(e) ** 2).sum(axis=-1).mean()))


@pytest.fixture(scope="module")
def rng():
    return np.random.default_rng(7)


def test_checkerboard_corners_agree_with_truth(rng):
    t = target("checkerboard-9x6")
    tex = BoardTexture(t)
    errs = []
    for view in session_views(RIG, tex.geometry, "intrinsics", 4, rng, partial_fraction=0.0):
        img, truth = render_board_view(RIG, view, tex, rng)
        found, _ = detect_checkerboard(img, t)
        if found is not None:
            errs.append(matched_errors(found, truth))
    assert len(errs) >= 2
    assert rms(np.concatenate(errs)) < 0.05


def test_charuco_corners_agree_with_truth(rng):
    t = target("charuco-10x7")
    tex = BoardTexture(t)
    det = cv2.aruco.CharucoDetector(charuco_board(t))
    errs = []
    for view in session_views(RIG, tex.geometry, "intrinsics", 4, rng, partial_fraction=0.0):
        img, truth = render_board_view(RIG, view, tex, rng)
        corners, ids, _, _ = det.detectBoard(img)
        if ids is None:
            continue
        corners = cv2.cornerSubPix(img, corners.astype(np.float32), (5, 5), (-1, -1), CRIT).reshape(-1, 2)
        errs.append(corners - truth["q_px"][ids.ravel()])  # ids index the truth directly
    assert len(errs) >= 3
    assert rms(np.concatenate(errs)) < 0.05


def test_aprilgrid_tag_corners_agree_with_truth_once_refined(rng):
    t = target("aprilgrid-6x6")
    tex = BoardTexture(t)
    params = cv2.aruco.DetectorParameters()
    params.markerBorderBits = t.tagBorderBits
    det = cv2.aruco.ArucoDetector(cv2.aruco.getPredefinedDictionary(APRILTAG_DICTIONARY), params)
    raw_errs, errs = [], []
    for view in session_views(RIG, tex.geometry, "intrinsics", 3, rng, partial_fraction=0.0):
        img, truth = render_board_view(RIG, view, tex, rng)
        corners, ids, _ = det.detectMarkers(img)
        assert ids is not None and len(ids) >= 12
        assert set(ids.ravel()) <= set(range(36))
        c = np.concatenate([x.reshape(4, 2) for x in corners]).astype(np.float32)
        cid = np.concatenate([4 * int(k) + np.arange(4) for k in ids.ravel()])
        q = truth["q_px"][cid]  # ids of an AprilGrid are 4 * tag + corner, in truth order
        raw_errs.append(c - q)
        errs.append(cv2.cornerSubPix(img, c.reshape(-1, 1, 2), (5, 5), (-1, -1), CRIT).reshape(-1, 2) - q)
    assert rms(np.concatenate(errs)) < 0.1
    assert rms(np.concatenate(raw_errs)) > 0.5  # OpenCV's unrefined tag corners sit inside the true ones


def test_plain_calibrate_camera_recovers_fx(rng):
    t = target("checkerboard-9x6")
    tex = BoardTexture(t)
    obj = target_geometry(t).corners_m.astype(np.float32)
    obj_pts, img_pts = [], []
    for view in session_views(RIG, tex.geometry, "intrinsics", 14, rng, partial_fraction=0.0):
        img, truth = render_board_view(RIG, view, tex, rng, ss=2)
        found, _ = detect_checkerboard(img, t)
        if found is None:
            continue
        # OpenCV may start from either end: order by the nearest true corner
        d = np.linalg.norm(found[:, None] - truth["q_px"][None], axis=-1)
        order = d.argmin(axis=1)
        obj_pts.append(obj[order])
        img_pts.append(found.astype(np.float32))
    assert len(obj_pts) >= 8
    rms_px, K, dist, _, _ = cv2.calibrateCamera(obj_pts, img_pts, RIG.camera.image_size_px, None, None)
    assert rms_px < 0.1
    assert abs(K[0, 0] / RIG.camera.fx - 1) < 1e-3
    assert abs(K[1, 1] / RIG.camera.fy - 1) < 1e-3


def test_solvepnp_on_plumb_board_recovers_pitch(rng):
    t = target("checkerboard-9x6")
    tex = BoardTexture(t)
    obj = target_geometry(t).corners_m
    for view in session_views(RIG, tex.geometry, "plumb", 2, rng):
        img, truth = render_board_view(RIG, view, tex, rng)
        found, _ = detect_checkerboard(img, t)
        assert found is not None
        order = np.linalg.norm(found[:, None] - truth["q_px"][None], axis=-1).argmin(axis=1)
        ok, rvec, tvec = cv2.solvePnP(obj[order], found.astype(np.float64), RIG.camera.K, RIG.camera.dist_array)
        R_cam_board, _ = cv2.Rodrigues(rvec)
        g_cam = R_cam_board @ [0.0, 1.0, 0.0]  # the plumb board's y axis is gravity
        pitch = np.degrees(np.arcsin(g_cam[2]))
        roll = np.degrees(np.arctan2(g_cam[0], g_cam[1]))
        assert abs(pitch - RIG.pitch_deg) < 0.05 and abs(roll - RIG.roll_deg) < 0.05
        # and the truth pose says the same
        assert np.allclose((R_level_cam(RIG.pitch_rad, RIG.roll_rad) @ view.pose.R_cam_board)[:, 1], [0, 1, 0])


def test_level_board_lies_on_the_rail_plane(rng):
    geo = target_geometry(target("checkerboard-9x6"))
    R_lc = R_level_cam(RIG.pitch_rad, RIG.roll_rad)
    for view in session_views(RIG, geo, "level", 3, rng):
        p_level = (geo.corners_m @ view.pose.R_cam_board.T + view.pose.t_cam_board_m) @ R_lc.T
        assert np.allclose(p_level[:, 1], RIG.height_above_rail_m)


@pytest.mark.parametrize("defects", [
    Defects(bow_m=0.015),
    Defects(velocity_cam_mps=(1.2, 0.3, 0.0)),
])
def test_corrupt_views_keep_exact_truth(rng, defects):
    """A bowed or moving board moves the corners; the truth moves with them."""
    t = target("checkerboard-9x6")
    tex = BoardTexture(t)
    view = session_views(RIG, tex.geometry, "intrinsics", 1, np.random.default_rng(3), partial_fraction=0.0)[0]
    bad = CalibView(view.pose, defects, view.light)
    img, truth = render_board_view(RIG, bad, tex, rng)
    _, flat = render_board_view(RIG, view, tex, rng)
    found, _ = detect_checkerboard(img, t)
    assert found is not None
    moved = np.linalg.norm(truth["q_px"] - flat["q_px"], axis=-1)
    assert moved.max() > 0.3  # the defect is visible in the pixels
    assert rms(matched_errors(found, truth)) < 0.06


def test_synth_calib_cli_writes_session_with_truth(tmp_path):
    import json

    from conftest import run_cli
    from sim.cli import app

    out = tmp_path / "plumb"
    r = run_cli(app, "synth", ["calib", "--target", str(SHIPPED_FLEET / "targets" / "aprilgrid-6x6.yaml"),
                               "--kind", "plumb", "--views", "2", "--out", str(out), "--json"])
    assert r.exit_code == 0, r.stderr
    summary = json.loads(r.stdout)
    assert summary["views"] == 2 and summary["target_type"] == "aprilgrid"
    recs = [json.loads(ln) for ln in (out / "truth.jsonl").read_text().splitlines()]
    assert [rec["file"] for rec in recs] == ["view_000.png", "view_001.png"]
    assert all((out / rec["file"]).exists() for rec in recs)
    R_level_board = np.array(recs[0]["pose"]["R_level_board"])
    assert np.allclose(R_level_board[:, 1], [0, 1, 0], atol=1e-9)  # hung plumb
    assert recs[0]["camera"]["pitch_deg"] == 8.0


def test_make_target_png_and_pdf(tmp_path):
    from PIL import Image

    from calib.cli import app
    from conftest import run_cli

    png = tmp_path / "cb.png"
    r = run_cli(app, "calib", ["make-target", str(SHIPPED_FLEET / "targets" / "checkerboard-9x6.yaml"),
                               "--out", str(png), "--dpi", "200", "--margin-mm", "10", "--json"])
    assert r.exit_code == 0, r.stderr
    im = Image.open(png)
    assert abs(im.info["dpi"][0] - 200) < 0.01
    # 10 x 7 squares of 50 mm + 2 x 10 mm margin, at 200 dpi
    assert im.size == (round(0.52 / 0.0254 * 200), round(0.37 / 0.0254 * 200))
    a = np.asarray(im)
    px = 200 / 25.4  # pixels per mm
    assert a[int(15 * px), int(15 * px)] == 0 and a[int(15 * px), int(65 * px)] == 255  # top-left square black
    r = run_cli(app, "calib", ["make-target", str(SHIPPED_FLEET / "targets" / "aprilgrid-6x6.yaml"),
                               "--out", str(tmp_path / "ag.pdf")])
    assert r.exit_code == 0 and (tmp_path / "ag.pdf").read_bytes()[:5] == b"%PDF-"
    r = run_cli(app, "calib", ["make-target", str(SHIPPED_FLEET / "targets" / "aprilgrid-6x6.yaml"),
                               "--out", str(tmp_path / "ag.tiff")])
    assert r.exit_code == 1 and "--out must end in .png or .pdf" in r.stderr


def test_one_bit_tag_borders_render_and_detect(rng):
    """Targets printed by other tools than Kalibr carry a 1-bit tag border."""
    import dataclasses

    from calib.detect import detect_corners

    t = dataclasses.replace(target("aprilgrid-6x6"), tagBorderBits=1)
    tex = BoardTexture(t)
    view = session_views(RIG, tex.geometry, "plumb", 1, rng)[0]
    img, truth = render_board_view(RIG, view, tex, rng, ss=2)
    d = detect_corners(img, t)
    assert d.count >= 16
    lut = {int(k): i for i, k in enumerate(truth["ids"])}
    e = d.q_px - truth["q_px"][[lut[int(k)] for k in d.ids]]
    assert rms(e) < 0.1
    two = detect_corners(img, target("aprilgrid-6x6"))  # told the wrong border, it finds nothing
    assert two.count < d.count
