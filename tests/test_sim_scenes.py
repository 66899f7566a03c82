"""Rendered turnout scenes: the truth is exact and consistent with the pixels."""

import json

import cv2
import numpy as np
import pytest

from calib.level import rays_level
from conftest import run_cli
from sim.presets import preset_sequence
from sim.rig import default_rig
from sim.scene import Lighting, Scene, TrainGeometry
from sim.turnout import render_scene

RIG8, RIG5 = default_rig(8.0), default_rig(5.0)
GEOM = TrainGeometry(window_height_m=0.793)


def side_range(rig, line, q_px):
    """Horizontal range at which rays through q_px meet the truth side line."""
    v = rays_level(rig.camera, q_px, rig.pitch_rad, rig.roll_rad)
    p = np.array([line["x_m"], line["z_m"]])
    h = np.radians(line["heading_deg"])
    n = np.array([np.cos(h), -np.sin(h)])  # normal of the line in (X, Z)
    s = (p @ n) / (v[..., 0] * n[0] + v[..., 2] * n[1])
    return np.hypot(s * v[..., 0], s * v[..., 2]), rig.height_above_rail_m - s * v[..., 1]


@pytest.fixture(scope="module")
def frames():
    out = {}
    for name, rig in (("parallel", RIG8), ("glare", RIG8), ("windows-only", RIG5), ("single-car", RIG5)):
        seq = preset_sequence(name, rig, GEOM, 3, np.random.default_rng(1))
        out[name] = (rig, [render_scene(rig, s, np.random.default_rng(i), sensor=sen) for i, (s, sen) in enumerate(seq)])
    return out


@pytest.mark.parametrize("preset", ["parallel", "glare", "windows-only", "single-car"])
def test_stored_range_is_the_range_of_the_mid_height_ray(frames, preset):
    rig, rendered = frames[preset]
    n_cols = 0
    for fr in rendered:
        assert fr.instances, "every preset frame shows at least one band"
        for inst in fr.instances:
            cols = inst["columns"]
            u = np.array([c["u"] for c in cols])
            vt = np.array([c["v_top"] for c in cols])
            vb = np.array([c["v_bottom"] for c in cols])
            r = np.array([c["range_m"] for c in cols])
            got, _ = side_range(rig, inst["side_line"], np.stack([u, (vt + vb) / 2], -1))
            assert np.abs(got - r).max() < 1e-3
            _, h_top = side_range(rig, inst["side_line"], np.stack([u, vt], -1))
            _, h_bot = side_range(rig, inst["side_line"], np.stack([u, vb], -1))
            assert np.abs(h_top - (GEOM.window_bottom_above_rail_m + GEOM.window_height_m)).max() < 1e-4
            assert np.abs(h_bot - GEOM.window_bottom_above_rail_m).max() < 1e-4
            n_cols += len(cols)
    assert n_cols > 100


def test_ranges_follow_the_rig(frames):
    near = [c["range_m"] for fr in frames["parallel"][1] for i in fr.instances for c in i["columns"] if c["edges_visible"]]
    far = [c["range_m"] for fr in frames["single-car"][1] for i in fr.instances for c in i["columns"] if c["edges_visible"]]
    assert 10 < np.median(near) < 50 and 40 < np.median(far) < 110


def test_mask_covers_the_visible_band_columns(frames):
    for rig, rendered in frames.values():
        for fr in rendered:
            for inst in fr.instances:
                inside = 0
                vis = [c for c in inst["columns"] if c["edges_visible"] and c["v_bottom"] - c["v_top"] > 4]
                for c in vis:
                    u, v = int(round(c["u"])), int(round((c["v_top"] + c["v_bottom"]) / 2))
                    inside += fr.mask[v, u] == inst["mask_id"]
                assert inside >= 0.95 * len(vis)
                # the outlines hold the band: its visible columns' mid points lie inside one of its parts'
                # polygons, or within a pixel of it (signed distance, positive inside)
                polys = [np.array(p, np.float32).reshape(-1, 1, 2) for p in inst["polygons"]]
                assert inst["polygon"] == inst["polygons"][0]
                dist = [max(cv2.pointPolygonTest(p, (float(c["u"]), float((c["v_top"] + c["v_bottom"]) / 2)), True)
                            for p in polys) for c in vis]
                assert min(dist, default=0.0) >= -1.0, dist


def test_occluder_and_border_clip_bands(frames):
    rig, rendered = frames["parallel"]
    insts = [i for fr in rendered for i in fr.instances]
    assert any(i["clipped"] for i in insts)
    assert any(not c["edges_visible"] for i in insts for c in i["columns"])


def test_glare_is_bright_and_windows_only_is_dark(frames):
    glare = frames["glare"][1][0].image
    dark = frames["windows-only"][1][0]
    assert (glare >= 250).sum() > 50  # saturated headlights
    body = dark.image[(dark.mask == 0)]
    assert np.median(body) < 20


def test_empty_scene_has_no_band():
    fr = render_scene(RIG8, Scene(None, lighting=Lighting()), np.random.default_rng(0))
    assert fr.instances == [] and fr.mask.max() == 0


def test_same_seed_same_frame():
    seq = preset_sequence("random", RIG8, GEOM, 2, np.random.default_rng(5))
    seq2 = preset_sequence("random", RIG8, GEOM, 2, np.random.default_rng(5))
    a = render_scene(RIG8, *seq[1][:1], np.random.default_rng(1), sensor=seq[1][1]).image
    b = render_scene(RIG8, *seq2[1][:1], np.random.default_rng(1), sensor=seq2[1][1]).image
    assert np.array_equal(a, b)


def test_random_sampler_covers_empty_frames_and_trains():
    rng = np.random.default_rng(11)
    seq = preset_sequence("random", RIG8, GEOM, 60, rng)
    empty = sum(1 for s, _ in seq if not s.has_train or not s.side_visible)
    assert 2 <= empty <= 20
    assert len({round(s.track.heading_deg) for s, _ in seq if s.has_train}) > 10


def test_synth_scene_cli_writes_yolo_dataset(tmp_path):
    from sim.cli import app

    r = run_cli(app, "synth", ["scene", "--preset", "parallel", "--frames", "5", "--format", "yolo",
                               "--out", str(tmp_path / "y"), "--supersampling", "1", "--json"])
    assert r.exit_code == 0, r.stderr
    out = json.loads(r.stdout)
    assert out["splits"] == {"train": 3, "val": 1, "test": 1}
    labels = list((tmp_path / "y" / "labels").rglob("*.txt"))
    assert len(labels) == 5
    rows = [ln.split() for p in labels for ln in p.read_text().splitlines()]
    assert rows and all(r[0] == "0" and len(r) % 2 == 1 for r in rows)
    vals = np.array([float(x) for r in rows for x in r[1:]])
    assert vals.min() >= 0 and vals.max() <= 1
    assert "names:\n  0: window_band" in (tmp_path / "y" / "data.yaml").read_text()
    truth = [json.loads(ln) for ln in (tmp_path / "y" / "truth.jsonl").read_text().splitlines()]
    assert [t["frame"] for t in truth] == list(range(5)) and truth[0]["file"].startswith("images/")


def test_synth_cli_bad_input_is_one_line(tmp_path):
    from sim.cli import app

    r = run_cli(app, "synth", ["scene", "--preset", "sunny", "--out", str(tmp_path / "x")])
    assert r.exit_code == 1 and r.stderr.strip() == "error: --preset: must be one of parallel, glare, windows-only, single-car, station, open-air-day, random, got 'sunny'"
    r = run_cli(app, "synth", ["calib", "--target", str(tmp_path / "none.yaml"), "--kind", "plumb", "--views", "2",
                               "--out", str(tmp_path / "c")])
    assert r.exit_code == 1 and "none.yaml: file not found" in r.stderr
    assert not (tmp_path / "x").exists()


def test_synth_scene_mp4_reads_back(tmp_path):
    from sim.cli import app

    r = run_cli(app, "synth", ["scene", "--preset", "single-car", "--frames", "3", "--format", "mp4",
                               "--out", str(tmp_path / "v"), "--supersampling", "1", "--pitch-deg", "5", "--json"])
    assert r.exit_code == 0, r.stderr
    cap = cv2.VideoCapture(str(tmp_path / "v" / "scene.mp4"))
    n = 0
    while cap.read()[0]:
        n += 1
    assert n == 3
    truth = [json.loads(ln) for ln in (tmp_path / "v" / "truth.jsonl").read_text().splitlines()]
    assert [t["file"] for t in truth] == ["scene.mp4#0", "scene.mp4#1", "scene.mp4#2"]


def test_a_band_seen_in_pieces_is_one_yolo_label_line_holding_every_piece(frames):
    """A car split by the pillar is one instance in truth.jsonl: the YOLO export writes one line for it, the
    pieces' joined outline, which holds exactly the pixels of its pieces (the joins add no pixel centre)."""
    from estimator.segment import rasterize
    from sim.dataset import join_pieces, yolo_label_lines

    split = 0
    for rig, rendered in frames.values():
        w, h = rig.camera.image_size_px
        for fr in rendered:
            lines = yolo_label_lines(fr.instances, w, h)
            assert len(lines) == len(fr.instances)
            for inst, line in zip(fr.instances, lines):
                joined = join_pieces(inst["polygons"])
                p = np.array([float(x) for x in line.split()[1:]]).reshape(-1, 2) * [w, h] - 0.5
                np.testing.assert_allclose(p, joined, atol=1e-3)  # 6 decimals of the image size
                pieces = np.zeros((h, w), bool)
                for q in inst["polygons"]:
                    pieces |= rasterize(np.array(q, np.float64), (h, w))
                assert np.array_equal(rasterize(joined, (h, w)), pieces)
                split += len(inst["polygons"]) > 1
    assert split > 0  # the pillar did split some car


def test_pieces_are_joined_left_to_right_into_one_outline_of_their_union():
    from estimator.segment import rasterize
    from sim.dataset import join_pieces

    a = [[10, 5], [20, 5], [20, 15], [10, 15]]
    b = [[40, 6], [50, 6], [50, 16], [40, 16]]
    c = [[70, 4], [75, 4], [75, 12], [70, 12]]
    union = np.zeros((30, 100), bool)
    for p in (a, b, c):
        union |= rasterize(np.array(p, np.float64), (30, 100))
    for order in ((a, b, c), (c, a, b), (b, c, a)):
        joined = join_pieces(list(order))
        assert len(joined) == 4 + 4 + 4 + 2 * 2  # every corner once, each join's two ends twice
        assert np.array_equal(rasterize(joined, (30, 100)), union)
    np.testing.assert_array_equal(join_pieces([a]), a)


def test_synth_scene_setting_fixes_the_random_samplers_place(tmp_path):
    from sim.cli import app

    r = run_cli(app, "synth", ["scene", "--preset", "random", "--setting", "open-air-day", "--frames", "4",
                               "--out", str(tmp_path / "d"), "--supersampling", "1", "--format", "jpg", "--json"])
    assert r.exit_code == 0, r.stderr
    assert json.loads(r.stdout)["setting"] == "open-air-day"
    truth = [json.loads(ln) for ln in (tmp_path / "d" / "truth.jsonl").read_text().splitlines()]
    # by day, every frame: open air (no tunnel), a sky, and no lamps of our own
    assert all(not t["scene"]["lighting"]["tunnel"] and t["scene"]["lighting"]["sky"] >= 0.5
               and not t["scene"]["lighting"]["own_headlights"] for t in truth)
    # a fixed place for the other presets, or an unknown one: one line, nothing written
    for args, message in ((["--preset", "parallel", "--setting", "tunnel"], "--setting: only with --preset random"),
                          (["--preset", "random", "--setting", "moon"], "--setting: must be one of plain, station")):
        r = run_cli(app, "synth", ["scene", *args, "--out", str(tmp_path / "x")])
        assert r.exit_code == 1 and message in r.stderr and not (tmp_path / "x").exists()
