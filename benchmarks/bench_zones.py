"""Zone decisions on moving sequences with the shipped model (issue 18).

Sequences rendered once into ``out/bench-zones/`` and kept (``synth sequence``'s
``sim.sequences.line_sequence``): the camera standing on T1 of a copy of the example line
at chainage 0, pitched 5 deg down, with one zone added where it sees T2 whole
(``T2-bench``, T2 from 45 m to 75 m); a target train of three cars on T2 passing at a
steady speed (10 seeds), running in, standing and running on (3), passing behind a pillar
(3), with headlights and overexposed frames (3), with frames dropped (3), seen from a camera train
moving off (3, placed by its odometry as ``estimate run --odometry``): 25 sequences of
200 frames at 25 frames/s, the train at 8-16 m/s; and a train on T2 coming towards T1 that takes
the crossover X1, stands on it and backs out (3 sequences of ``CROSSOVER_FRAMES``, each car drawn on
its chord); two trains on T2 coming towards the camera, the second 40-60 m behind the first (3). Each is ranged by ``estimate run``'s loop (``run_frames``,
2 workers) with the line, each frame at its truth's time, and its zone decisions scored
against the geometric truth (``estimator.evaluate.zone_scores``). Targets:

- false clear (clear while the zone is occupied or not wholly visible): 0;
- false occupied: at most 1 % of the zone-frames truly not occupied;
- unknown while the zone is truly visible (and empty): at most 2 %;
- latency: every entry decided occupied within 3 frames of its first occupied frame with a
  rangeable band;
- cost: tracking and zone decisions at most 1 ms a frame (replayed in one process from the
  records' detections, median of 3 passes).

Tracks (``estimator.evaluate.track_scores``, as ``estimate eval`` scores them): per sequence, the confirmed
track ids matched to each true car (a switch: more than one; target 0), the speed RMSE after the first
second (target, over all sequences: at most 0.3 m/s); beyond 45 m, on the frames a matched track was seen,
its centre RMSE filtered against the frame's own observation's (target: at most half); the tracks' chainage
sigmas against their errors, a track the unit (target: band z RMS inside its 95 % interval for honest sigmas).

Unknown while visible is also told by when it falls (``unknown_while_visible_by_phase``): the run's first
second, 0.3 s before a true entry or after an exit, or steady; not a target, the reading of the one above.

The example line's own zones are scored too: from T1:0 neither can be cleared (the
crossover leaves the camera's track ahead: end on), so they test that nothing calls them
clear. Renders: optimistic bounds (one target train, a tunnel without clutter).
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
import yaml

sys.path.insert(0, str(Path(__file__).parent))
from targets import Target, add_readme_flag, finish  # noqa: E402

from calib.config.files import load_line  # noqa: E402
from calib.config.schema import Mounting  # noqa: E402
from estimator.bandgeometry import Calibration  # noqa: E402
from estimator.evaluate import FAR_M, TRANSITION_S, WARM_UP_S, track_errors, track_scores, zone_scores  # noqa: E402
from estimator.learned import SHIPPED_MODEL_DIR, ModelSegmenter  # noqa: E402
from estimator.pipeline import Estimator, EstimatorSettings  # noqa: E402
from estimator.runner import mark_observed, observations, run_frames  # noqa: E402
from estimator.sources import Frame  # noqa: E402
from estimator.stock import StockCandidate  # noqa: E402
from estimator.tracking import Tracker  # noqa: E402
from estimator.trains import TrainGrouper  # noqa: E402
from estimator.train_setup import camera_placer_of, track_sides_of, zone_decider_of  # noqa: E402
from sim.dataset import write_sequence  # noqa: E402
from sim.rig import default_rig  # noqa: E402
from sim.scene import TrainGeometry  # noqa: E402
from sim.sequences import line_sequence  # noqa: E402

EXAMPLE = Path(__file__).parents[1] / "fleet_configs" / "lines" / "turnout-example.yaml"
GEOMETRY = TrainGeometry(window_height_m=0.793)
STOCK = (StockCandidate.exact("mtr-m-train-twl", GEOMETRY),)  # the renderer builds its cars exactly
PITCH = 5.0
AT = ("T1", 0.0)
FRAMES, FPS = 200, 25.0
RUNS = [("passing", k) for k in range(10)] + [(n, k) for n in ("stand", "pillar", "glare", "dropped", "moving",
                                                                "crossover", "following") for k in range(3)]
CROSSOVER_FRAMES = 500  # 20 s: running in to stand on the crossover, standing, backing out (sim.sequences)
ODOMETRY_SIGMA_M = 0.05  # the moving sequences' odometry (2 cm of noise) as estimate run --odometry-sigma-m
FALSE_OCCUPIED_MAX = 0.01
UNKNOWN_VISIBLE_MAX = 0.02
LATENCY_MAX = 3
COST_MAX_MS = 1.0
SPEED_RMSE_MAX = 0.3
FILTERED_RATIO_MAX = 0.5  # the filtered range RMSE beyond 45 m at most half the single-frame RMSE


def bench_line(root: Path) -> Path:
    """The example line with the benchmark's zone added (its own id and file)."""
    doc = yaml.safe_load(EXAMPLE.read_text())
    doc["line_id"] = "bench-zones"
    doc["zones"].append({"zone_id": "T2-bench", "description": "T2 where the camera at T1:0 pitched 5 deg sees it whole",
                         "track": "T2", "from_chainage_m": 45.0, "to_chainage_m": 75.0})
    path = root / "bench-zones.yaml"
    root.mkdir(parents=True, exist_ok=True)
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    return path


def _render_one(args) -> None:
    d, line_path, name, seed, frames = args
    line = load_line(line_path).model
    rig = default_rig(PITCH)
    seq = line_sequence(line, AT[0], AT[1], rig, GEOMETRY, name, frames, FPS, np.random.default_rng(seed))
    sys.stderr.write(f"rendering {d.name} ...\n")
    write_sequence(d, rig, seq, line.line_id, np.random.default_rng(seed + 1), ss=1)


def render(root: Path, line_path: Path, frames: int) -> list[Path]:
    """The sequences' folders, rendered where missing (two processes)."""
    jobs, dirs = [], []
    for i, (name, k) in enumerate(RUNS):
        d = root / f"{name}-{k}"
        dirs.append(d)
        if not (d / "truth.jsonl").exists():
            jobs.append((d, line_path, name, 1000 + 10 * i, CROSSOVER_FRAMES if name == "crossover" else frames))
    if jobs:
        with ProcessPoolExecutor(2, mp_context=multiprocessing.get_context("spawn")) as pool:
            list(pool.map(_render_one, jobs))
    return dirs


def _estimator(line_path: Path):
    rig = default_rig(PITCH)
    settings = EstimatorSettings(Calibration(rig.camera, rig.pitch_rad, rig.roll_rad), STOCK,
                                 camera_height_above_rail_m=rig.height_above_rail_m,
                                 line=track_sides_of(line_path, f"{AT[0]}:{AT[1]:g}", Mounting())[0])
    return settings


def sequence_line(d: Path, line_path: Path) -> Path:
    """The line as surveyed for sequence ``d``: with the occluders its world adds (a pillar sequence's pillar)."""
    added = json.loads((d / "sequence.json").read_text()).get("added_occluders") or []
    if not added:
        return line_path
    doc = yaml.safe_load(line_path.read_text())
    for k, o in enumerate(added):
        doc["occluders"].append({"occluder_id": f"PX{k}", "kind": "pillar", "top_m": o["top_m"],
                                 "footprint": [{"x_m": x, "y_m": y} for x, y in o["footprint"]]})
    out = d / "line" / line_path.name
    out.parent.mkdir(exist_ok=True)
    out.write_text(yaml.safe_dump(doc, sort_keys=False))
    return out


def _run(d: Path, line_path: Path, model: Path) -> tuple[list, list]:
    """The sequence ranged by ``estimate run``'s loop; its records kept beside it (``records.jsonl``, for ``--replay``)."""
    truth = [json.loads(x) for x in (d / "truth.jsonl").read_text().splitlines()]
    line_path = sequence_line(d, line_path)
    settings = _estimator(line_path)
    seg = ModelSegmenter(model, threads=1)
    est = Estimator(settings, seg)
    zones = zone_decider_of(line_path, settings, seg.conditions)
    frames = [Frame(i, str(d / t["file"]), t["time_s"], None, path=str(d / t["file"])) for i, t in enumerate(truth)]
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "r.jsonl"
        run_frames(est, iter(frames), out, workers=2, zones=zones, placer=_placer(d, line_path))
        text = out.read_text()
    (d / "records.jsonl").write_text(text)
    return truth, [json.loads(x) for x in text.splitlines()]


def _placer(d: Path, line_path: Path):
    """A moving sequence's camera placer (its odometry, as ``estimate run --odometry`` reads it), else None."""
    odometry = d / "odometry.jsonl"
    if not odometry.exists():
        return None
    return camera_placer_of(line_path, f"{AT[0]}:{AT[1]:g}", Mounting(), odometry, 0.0, ODOMETRY_SIGMA_M)


def _decided(d: Path, line_path: Path, truth: list, recs: list, conditions: tuple) -> tuple[list, float, int]:
    """Tracking and zone decisions replayed in this process from the records' detections: the records with
    their ``tracks`` and ``zones`` decided again, the seconds spent and the frames."""
    line_path = sequence_line(d, line_path)
    settings = _estimator(line_path)
    stocks = {c.stock_id: c for c in settings.stocks}
    tracker, zones = Tracker(joins=settings.line.joins), zone_decider_of(line_path, settings, conditions)
    grouper = TrainGrouper()
    placer = _placer(d, line_path)
    out, spent = [], 0.0
    for t, r in zip(truth, recs):
        t0 = time.perf_counter()
        place = settings.line
        if placer is not None:
            place, why = placer.at(t["time_s"])
            if place is None:
                out.append({**r, "tracks": [x.state() for x in tracker.update(t["time_s"], [])],
                            "zones": zones.unknown(why)})
                spent += time.perf_counter() - t0
                continue
            zones.move(place)
        obs = observations(r["detections"], place, stocks)
        mark_observed(r["detections"], obs)
        live = tracker.update(t["time_s"], obs)
        trains = grouper.update(live)
        decisions = zones.decide(t["time_s"], live, r.get("conditions"))
        spent += time.perf_counter() - t0
        out.append({**r, "tracks": [x.state() for x in live], "trains": [x.state() for x in trains], "zones": decisions})
    return out, spent, len(recs)


def _replay_ms(line_path: Path, runs: list, conditions: tuple) -> float:
    """Tracking and zone decisions a frame (ms), replayed from the records' detections (median of 3 passes)."""
    passes = []
    for _ in range(3):
        spent, n = 0.0, 0
        for d, (truth, recs) in runs:
            _, s, k = _decided(d, line_path, truth, recs, conditions)
            spent, n = spent + s, n + k
        passes.append(1e3 * spent / n)
    return float(np.median(passes))


def _clearing_text(exits: list[dict]) -> str:
    """The frames from each true exit to ``clear``: their median and worst, and the exits never cleared."""
    n = [e["clearing_frames"] for e in exits if e["clearing_frames"] is not None]
    if not n:
        return "none decided clear"
    return (f"median {float(np.median(n)):g} frames, worst {max(n)} ({max(n) / FPS:.2f} s at {FPS:g} frames/s), "
            f"{len(exits) - len(n)} not cleared before the zone was entered again, left the view or the sequence ended")


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--model", type=Path, default=SHIPPED_MODEL_DIR)
    ap.add_argument("--data", type=Path, default=Path("out/bench-zones"))
    ap.add_argument("--frames", type=int, default=FRAMES)
    ap.add_argument("--replay", action="store_true",
                    help="decide again from the records the last run kept (tracking and zones only, no segmenter)")
    add_readme_flag(ap)
    args = ap.parse_args()
    conditions = ModelSegmenter(args.model, threads=1).conditions
    line_path = bench_line(args.data / "line")
    dirs = render(args.data, line_path, args.frames)
    runs, rows, per_zone = [], [], {}
    total = {"zone_frames": 0, "false_clear": 0, "false_occupied": 0, "not_occupied": 0, "unknown_while_visible": 0,
             "visible_empty": 0}
    entries, track_runs, phases, exits = [], [], {}, []
    for d in dirs:
        if args.replay and (d / "records.jsonl").exists():  # (a sequence without records yet is ranged)
            truth = [json.loads(x) for x in (d / "truth.jsonl").read_text().splitlines()]
            kept = [json.loads(x) for x in (d / "records.jsonl").read_text().splitlines()]
            recs = _decided(d, line_path, truth, kept, conditions)[0]
        else:
            truth, recs = _run(d, line_path, args.model)
        runs.append((d, (truth, recs)))
        sc = zone_scores(truth, recs)
        for k in total:
            total[k] += sc[k]
        entries += sc["entries"]
        exits += sc["exits"]
        for k, n in sc["unknown_while_visible_by_phase"].items():
            phases[k] = phases.get(k, 0) + n
        track_runs.append(track_errors(truth, recs))
        tf = track_scores(truth, runs=track_runs[-1:])
        rows.append(f"| {d.name} | {len(truth)} | {sc['decisions']['occupied']} / {sc['decisions']['clear']} / "
                    f"{sc['decisions']['unknown']} | {sc['false_clear']} | {sc['false_occupied']} | "
                    f"{sc['unknown_while_visible']} of {sc['visible_empty']} | "
                    f"{', '.join(str(e['latency_frames']) for e in sc['entries']) or '-'} | {tf['id_switches']} | "
                    f"{tf['speed_rmse_mps'] if tf['speed_rmse_mps'] is None else round(tf['speed_rmse_mps'], 2)} |")
        for t, r in zip(truth, recs):
            for z in r.get("zones") or ():
                per_zone.setdefault(z["zone"], {"occupied": 0, "clear": 0, "unknown": 0})[z["state"]] += 1
    cost = _replay_ms(line_path, runs, conditions)
    tracks = track_scores([], runs=track_runs)
    filtered, single = tracks["filtered_rmse_beyond_45_m"], tracks["single_frame_rmse_beyond_45_m"]
    ratio = filtered / single if filtered is not None and single else None
    sig = tracks["sigmas"]
    fo = total["false_occupied"] / total["not_occupied"] if total["not_occupied"] else None
    uv = total["unknown_while_visible"] / total["visible_empty"] if total["visible_empty"] else None
    lat = [e["latency_frames"] for e in entries]
    worst = max((x for x in lat if x is not None), default=None) if all(x is not None for x in lat) else None
    lines = [f"{len(dirs)} sequences, {sum(len(t) for _, (t, _) in runs)} frames, {total['zone_frames']} zone-frames, "
             f"{len(entries)} zone entries; the camera at T1:0 pitched {PITCH:g} deg, the shipped model, 2 workers.", "",
             "| sequence | frames | decided occupied / clear / unknown | false clear | false occupied "
             "| unknown while visible | entry latency (frames) | id switches | speed RMSE (m/s) |",
             "|---|---|---|---|---|---|---|---|---|", *rows, "",
             "| zone | occupied | clear | unknown |", "|---|---|---|---|",
             *[f"| {z} | {c['occupied']} | {c['clear']} | {c['unknown']} |" for z, c in per_zone.items()], "",
             f"Tracking and zone decisions: {cost:.3f} ms a frame (replayed, median of 3 passes). "
             f"Entries never decided occupied: {sum(x is None for x in lat)} of {len(lat)}.", "",
             f"Unknown while visible, by when ({WARM_UP_S:g} s warm-up, {TRANSITION_S:g} s about a true entry or "
             f"exit): warm-up {phases['warm_up']}, before an entry {phases['before_entry']}, after an exit "
             f"{phases['after_exit']}, steady {phases['steady']} of {phases['steady_frames']} steady visible empty "
             "zone-frames. Every sequence starts the product afresh and runs three cars past in 8 s: the rate is "
             "the transitions' (fail-safe margins), not a steady state's. Clearing after a true exit from the "
             f"wholly visible zone ({len(exits)} exits): {_clearing_text(exits)}.", "",
             f"Tracks beyond {FAR_M:g} m, on the {tracks['paired_samples']} frames a matched track was seen: centre "
             f"RMSE {filtered} m filtered against {single} m of the frames' own observations. Track sigmas "
             f"(chainage, after the first second, a track the unit): band z RMS {sig.get('band_z_rms', float('nan')):.2f} "
             f"over {sig.get('bands', 0)} tracks, {sig.get('band_z_rms_95', [float('nan')] * 2)[0]:.2f}-"
             f"{sig.get('band_z_rms_95', [float('nan')] * 2)[1]:.2f} were they honest. Trains (`estimator.trains`): "
             f"{tracks['train_id_switches']} train ids beyond one per true train (its cars in more than one train, "
             f"at once or in turn), {tracks['train_merges']} true trains beyond one per train id (two trains' cars "
             "taken for one train), not targets."]
    targets = [
        Target("false clear (zone-frames)", total["false_clear"], "<=", 0, "", "issue 18", ".0f"),
        Target("false occupied (share of the truly empty zone-frames)", fo, "<=", FALSE_OCCUPIED_MAX, "", "issue 18",
               ".4f"),
        Target("unknown while visible (share of the visible empty zone-frames)", uv, "<=", UNKNOWN_VISIBLE_MAX, "",
               "issue 18", ".4f"),
        Target("latency: worst entry (frames; unmeasured if any entry is never decided)", worst, "<=", LATENCY_MAX, "",
               "issue 18", ".0f"),
        Target("id switches in the sequences", tracks["id_switches"], "<=", 0, "", "issue 18", ".0f"),
        Target("tracks' speed RMSE after their first second (all sequences)", tracks["speed_rmse_mps"], "<=",
               SPEED_RMSE_MAX, "m/s", "issue 18", ".3f"),
        Target(f"tracks' centre RMSE beyond {FAR_M:g} m, filtered over single frames'", ratio, "<=", FILTERED_RATIO_MAX,
               "", "issue 18", ".3f"),
        Target("track sigmas: band z RMS (a track the unit) inside its 95 % interval for honest sigmas",
               sig.get("band_z_rms"), "in", tuple(sig.get("band_z_rms_95", (0.0, 0.0))), "", "issue 18", ".2f"),
        Target("tracking and decisions a frame", cost, "<=", COST_MAX_MS, "ms", "issue 18", ".3f"),
    ]
    print("\n".join(lines))
    return finish("bench_zones", "\n".join(lines), targets, readme=not (args.no_readme or args.replay),
                  note=f"model {args.model}, sequences from {args.data}")


if __name__ == "__main__":
    sys.exit(main())
