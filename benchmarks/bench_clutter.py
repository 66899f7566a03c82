"""Clutter, daylight and bounded frame time with the shipped model (issue 17).

Held-out rendered frames (seeds the training data does not use), rendered once
into ``out/bench-clutter/`` and kept:

- ``cluttered/pitch{8,5}``: turnout frames in a station or a tunnel with lit
  panels at window height, platform-edge light lines, light strips, door
  headers, signs, signals, lens flare (``sim.presets.random_frame``, settings
  "station" and "tunnel", a train always in view); ``twins/pitch{8,5}``: each
  frame's uncluttered twin (the same trains, lights, sensor noise);
- ``daylight/pitch{8,5}``: open air by day (``open-air-day``): bright bodies,
  darker windows, the sky, buildings with rows of windows, poles, rain.

Each set is ranged by ``estimate run``'s loop (``run_frames``) with the shipped
model and scored against its truth (``estimate eval``'s scores). Targets:

- cluttered: phantom bands (ranged or unranged bands on no train,
  ``false_positives``) at most 0.02 a frame; recall of rangeable bands at least
  0.98; range RMSE at most 1.10 times the twins';
- daylight: recall at least 0.95; no phantom;
- frame time with 2 workers (``process_ms`` of each record, every frame
  ranged ``REPEAT`` times): cluttered p99 at most twice the twins' median,
  p99.9 at most 150 ms.

The targets are read without a line file (the train config's lateral limit:
any side within 8 m plus a diverging track's 8 deg). Each set is also ranged
"with the line" (information, no target): each frame's line holds the camera's
track and its target train's (from the frame's truth: what a surveyed line of
that place would say), and a band's side must lie beside one of them
(docs/lines.md).

Figures are optimistic bounds: these are renders. Real footage has what no
renderer of ours has thought of.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from dataclasses import replace
from pathlib import Path

import cv2
import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from targets import Target, add_readme_flag, finish  # noqa: E402

from calib.track_geometry import CameraOnTrack, TrackPath  # noqa: E402
from estimator.bandgeometry import Calibration  # noqa: E402
from estimator.evaluate import score_scene  # noqa: E402
from estimator.learned import SHIPPED_MODEL_DIR, ModelSegmenter  # noqa: E402
from estimator.pipeline import Estimator, EstimatorSettings  # noqa: E402
from estimator.plausibility import TrackSides  # noqa: E402
from estimator.runner import run_frames  # noqa: E402
from estimator.sources import iter_frames  # noqa: E402
from estimator.stock import StockCandidate  # noqa: E402
from sim.dataset import write_frames  # noqa: E402
from sim.presets import random_frame  # noqa: E402
from sim.rig import default_rig  # noqa: E402
from sim.scene import TrainGeometry  # noqa: E402

GEOMETRY = TrainGeometry(window_height_m=0.793)
STOCK = (StockCandidate.exact("mtr-m-train-twl", GEOMETRY),)  # the renderer builds its cars exactly
PITCHES = (8.0, 5.0)
FRAMES = 24  # per set and pitch
REPEAT = 4  # each frame's time measured this often
PHANTOMS_MAX = 0.02
RECALL_MIN = 0.98
RMSE_RATIO_MAX = 1.10
DAY_RECALL_MIN = 0.95
P99_RATIO_MAX = 2.0
P999_MAX_MS = 150.0


def _frames(rig, setting: str, n: int, seed: int) -> list:
    """``n`` frames of the random sampler in ``setting`` with a train's side in view."""
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < n:
        scene, sensor = random_frame(rig, GEOMETRY, rng, setting)
        if not (scene.has_train and scene.side_visible and (setting == "open-air-day" or scene.cluttered)):
            continue
        # in a tunnel the sampler may put a left-hand train behind the tunnel's wall (no band in view): not here
        side_x = scene.side_plane()[0][0]
        if scene.lighting.tunnel and not scene.tunnel_left_x_m < side_x < scene.tunnel_right_x_m:
            continue
        out.append((scene, sensor))
    return out


def render(root: Path, frames: int = FRAMES) -> None:
    for pitch in PITCHES:
        rig = default_rig(pitch)
        sets = {"cluttered": None, "daylight": None}
        for name, settings, seed in (("cluttered", ("station", "tunnel"), 900), ("daylight", ("open-air-day",), 950)):
            d = root / name / f"pitch{pitch:g}"
            if (d / "truth.jsonl").exists() and (name != "cluttered" or (root / "twins" / f"pitch{pitch:g}" / "truth.jsonl").exists()):
                continue
            seq = []
            for k, st in enumerate(settings):
                seq += _frames(rig, st, frames // len(settings), seed + int(pitch) + 10 * k)
            sets[name] = seq
            sys.stderr.write(f"rendering {name} at {pitch:g} deg ({len(seq)} frames) ...\n")
            # the twins get the same sensor noise: the same generator state for both
            write_frames(d, rig, seq, name, np.random.default_rng(1), fmt="jpg")
            if name == "cluttered":
                write_frames(root / "twins" / f"pitch{pitch:g}", rig, [(s.uncluttered(), sen) for s, sen in seq], "twins",
                             np.random.default_rng(1), fmt="jpg")


def _run(d: Path, model: Path, repeat: int) -> tuple[dict, list[float]]:
    """Scores of a set (each frame once) and every frame's ``process_ms`` over ``repeat`` runs, 2 workers."""
    truth = [json.loads(x) for x in (d / "truth.jsonl").read_text().splitlines()]
    cam = truth[0]["camera"]
    rig = default_rig(cam["pitch_deg"])
    cal = Calibration(rig.camera, rig.pitch_rad, rig.roll_rad)
    est = Estimator(EstimatorSettings(cal, STOCK, camera_height_above_rail_m=cam["height_above_rail_m"]),
                    ModelSegmenter(model, threads=1))
    files = [str(d / t["file"]) for t in truth]
    times = []
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "r.jsonl"
        run_frames(est, iter_frames(files * repeat, defer_images=True), out, workers=2)
        recs = [json.loads(x) for x in out.read_text().splitlines()]
    times = [r["process_ms"] for r in recs]
    once = recs[:len(files)]
    score = score_scene(d / "truth.jsonl", once)
    score["frames"] = len(files)
    score["rejected"] = sum(len(r["rejected"]) for r in once)
    score["rejected_by_check"] = {}
    for r in once:
        for b in r["rejected"]:
            score["rejected_by_check"][b["check"]] = score["rejected_by_check"].get(b["check"], 0) + 1
    return score, times


def _line_of(truth_frame: dict) -> TrackSides:
    """The frame's line: the camera's own track and its target's, in a ground frame with x along the camera's
    axis (level Z) and y to its left (level -X); the camera at the origin, heading 0."""
    own = TrackPath(-100.0, 0.0, 0.0, -100.0, ((600.0, 0.0),))
    tracks = [("own", own)]
    t = truth_frame["scene"].get("track")
    if truth_frame["scene"].get("has_train") and t:
        h = -np.radians(t["heading_deg"])  # level heading: from Z towards X (right), ground's from x towards y (left)
        x0, y0 = t["z_m"] - 300.0 * np.cos(h), -t["x_m"] - 300.0 * np.sin(h)
        tracks.append(("target", TrackPath(float(x0), float(y0), float(h), 0.0, ((600.0, 0.0),))))
    return TrackSides(CameraOnTrack(0.0, 0.0, 0.0), tuple(tracks))


def _run_with_lines(d: Path, model: Path) -> dict:
    """Scores of a set, each frame ranged once in this process with its own line (``_line_of``)."""
    truth = [json.loads(x) for x in (d / "truth.jsonl").read_text().splitlines()]
    cam = truth[0]["camera"]
    rig = default_rig(cam["pitch_deg"])
    base = EstimatorSettings(Calibration(rig.camera, rig.pitch_rad, rig.roll_rad), STOCK,
                             camera_height_above_rail_m=cam["height_above_rail_m"])
    est = Estimator(base, ModelSegmenter(model, threads=2))
    recs = []
    for t in truth:
        est.settings = replace(base, line=_line_of(t))
        recs.append(est.process(cv2.imread(str(d / t["file"]))).record(source=str(d / t["file"])))
    score = score_scene(d / "truth.jsonl", recs)
    score["frames"] = len(truth)
    return score


def _pct(times, q) -> float:
    return float(np.percentile(times, q)) if times else float("nan")


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--model", type=Path, default=SHIPPED_MODEL_DIR)
    ap.add_argument("--data", type=Path, default=Path("out/bench-clutter"))
    ap.add_argument("--frames", type=int, default=FRAMES)
    ap.add_argument("--repeat", type=int, default=REPEAT)
    add_readme_flag(ap)
    args = ap.parse_args()
    render(args.data, args.frames)
    res = {}
    for name in ("cluttered", "twins", "daylight"):
        scores, times = [], []
        for pitch in PITCHES:
            sc, t = _run(args.data / name / f"pitch{pitch:g}", args.model, args.repeat)
            scores.append(sc)
            times += t
        res[name] = (scores, times)
    lines = ["| set | pitch | frames | recall | phantoms (a frame) | RMSE (m) | rejected (by check) |",
             "|---|---|---|---|---|---|---|"]
    pooled = {}
    for name, (scores, times) in res.items():
        for pitch, s in zip(PITCHES, scores):
            lines.append(f"| {name} | {pitch:g} | {s['frames']} | {s.get('recall', float('nan')):.3f} "
                         f"| {s['false_positives']} ({s['false_positives'] / s['frames']:.3f}) | {s.get('rmse_m', float('nan')):.3f} "
                         f"| {s['rejected']} {json.dumps(s['rejected_by_check'])} |")
        n = sum(s["frames"] for s in scores)
        found = sum(s.get("found_bands", 0) for s in scores)
        truth = sum(s.get("truth_bands", 0) for s in scores)
        # the pooled RMSE: each scene's squared error weighted by its samples
        sq = sum(s.get("rmse_m", 0.0) ** 2 * s.get("samples", 0) for s in scores)
        m = sum(s.get("samples", 0) for s in scores)
        pooled[name] = {"frames": n, "phantoms_per_frame": sum(s["false_positives"] for s in scores) / n,
                        "recall": found / truth if truth else None, "rmse_m": float(np.sqrt(sq / m)) if m else None,
                        "p50_ms": _pct(times, 50), "p99_ms": _pct(times, 99), "p999_ms": _pct(times, 99.9),
                        "max_ms": max(times) if times else None}
    lines += ["", "| set | frames | recall | phantoms a frame | RMSE (m) | process_ms median / p99 / p99.9 / max (2 workers) |",
              "|---|---|---|---|---|---|"]
    for name, p in pooled.items():
        lines.append(f"| {name} | {p['frames']} | {p['recall']:.3f} | {p['phantoms_per_frame']:.3f} | {p['rmse_m']:.3f} "
                     f"| {p['p50_ms']:.1f} / {p['p99_ms']:.1f} / {p['p999_ms']:.1f} / {p['max_ms']:.1f} |")
    lines += ["", "With the line (information: each frame's line holds the camera's track and its target's):", "",
              "| set | frames | recall | phantoms a frame | RMSE (m) |", "|---|---|---|---|---|"]
    for name in ("cluttered", "twins", "daylight"):
        sc = [_run_with_lines(args.data / name / f"pitch{pitch:g}", args.model) for pitch in PITCHES]
        n, truth = sum(x["frames"] for x in sc), sum(x.get("truth_bands", 0) for x in sc)
        m = sum(x.get("samples", 0) for x in sc)
        rmse = float(np.sqrt(sum(x.get("rmse_m", 0.0) ** 2 * x.get("samples", 0) for x in sc) / m)) if m else float("nan")
        lines.append(f"| {name} | {n} | {sum(x.get('found_bands', 0) for x in sc) / truth if truth else float('nan'):.3f} "
                     f"| {sum(x['false_positives'] for x in sc) / n:.3f} | {rmse:.3f} |")
    c, t, d = pooled["cluttered"], pooled["twins"], pooled["daylight"]
    targets = [
        Target("cluttered: phantom bands a frame", c["phantoms_per_frame"], "<=", PHANTOMS_MAX, "", "issue 17", ".3f"),
        Target("cluttered: recall of rangeable bands", c["recall"], ">=", RECALL_MIN, "", "issue 17", ".3f"),
        Target("cluttered: range RMSE / the twins'", (c["rmse_m"] / t["rmse_m"]) if c["rmse_m"] and t["rmse_m"] else None,
               "<=", RMSE_RATIO_MAX, "", "issue 17", ".3f"),
        Target("daylight: recall of rangeable bands", d["recall"], ">=", DAY_RECALL_MIN, "", "issue 17", ".3f"),
        Target("daylight: phantom bands (sky, buildings)", d["phantoms_per_frame"] * d["frames"], "<=", 0, "", "issue 17", ".0f"),
        Target("cluttered: process_ms p99 / the twins' median", c["p99_ms"] / t["p50_ms"], "<=", P99_RATIO_MAX, "",
               "issue 17", ".2f"),
        Target("cluttered: process_ms p99.9", c["p999_ms"], "<=", P999_MAX_MS, "ms", "issue 17", ".1f"),
    ]
    print("\n".join(lines))
    return finish("bench_clutter", "\n".join(lines), targets, readme=not args.no_readme,
                  note=f"model {args.model}, frames from {args.data}, {args.repeat} timed runs a frame")


if __name__ == "__main__":
    sys.exit(main())
