"""Estimator benchmark: the seed paper's Table 3 beside ours, and frames per second.

Renders the four preset scenes (40 frames each, JPEG) at the default rig's 8 deg
pitch (15-45 m) and at 5 deg (45-100 m), commissions a train for each rig with
the tools (``synth calib``, ``calib intrinsics``, ``calib check-pitch``: the
demo's steps), and ranges every scene in the same run: the seed's method as
written (mask-contour edges, approx model) and ours (sub-pixel edges, exact
model) with the true intrinsics, and ours with the commissioned calibration.

    .venv/bin/python benchmarks/bench_estimator.py [--frames 40] [--data DIR] [--no-readme]

``--data`` keeps the rendered scenes (rendering is the slow part) for reuse.
Speed: JPEG decode included, annotation off, median of three passes: one
process (ranging latency), and ``estimate run``'s loop with 2 worker processes
(throughput on the 2 cores once running: each pass ranges the scene 4 times;
the workers' start, about a second, is left out).

Targets (issue 5; ``range_targets``, ``targets_of``), judged at the end: exit
code 3 when one is missed; the results and the target table go into this
benchmark's block of benchmarks/README.md unless ``--no-readme``. Per scene,
for ours with the true intrinsics and with the commissioned calibration:
range RMSE at most 0.15 m within 50 m (the 8 deg scenes, 15-45 m) and at most
0.5 m from 50 to 100 m (the 5 deg scenes, 45-100 m); |bias| under 0.05 m
within 50 m (the 8 deg scenes); coverage at least 0.95; recall at least 0.98;
no false positives. The sigmas, over all scenes' samples with the true
intrinsics: share within 2 sigma in [0.90, 0.98] (with the commissioned
calibration every sample shares that calibration's one error, so the share
measures one draw of it: printed, not judged). Speed: ``estimate run --workers
2`` at least 30 frames/s in every scene; the ranging process's peak memory
under 500 MB.
"""

from __future__ import annotations

import argparse
import glob
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

from calib.config.files import load_train
from estimator.bandgeometry import Calibration
from estimator.evaluate import pooled_sigma, scene_score
from estimator.pipeline import Estimator, EstimatorSettings
from estimator.runner import run_frames
from estimator.sources import iter_frames
from estimator.segment import ClassicalSegmenter
from estimator.stock import StockCandidate
from estimator.train_setup import calibration_of
from sim.dataset import write_scene
from sim.rig import default_rig
from sim.scene import TrainGeometry

sys.path.insert(0, str(Path(__file__).parent))
from targets import Target, add_readme_flag, finish  # noqa: E402

SCENES = ("parallel", "glare", "windows-only", "single-car")
PAPER_RMSE_M = {"parallel": 0.7020, "glare": 1.0203, "windows-only": 1.2598, "single-car": 0.5239}
GEOMETRY = TrainGeometry(window_height_m=0.793)  # the seed paper's stock; typical windows otherwise
STOCK = (StockCandidate.exact("mtr-m-train-twl", GEOMETRY),)  # the one stock the benchmarks range, built exactly by the renderer
METHODS = {"seed": ("seed", "approx"), "ours": ("subpixel", "exact")}


def _render(root: Path, frames: int) -> None:
    for pitch in (8.0, 5.0):
        for s in SCENES:
            out = root / f"pitch{pitch:g}" / s
            if (out / "truth.jsonl").exists():
                continue
            sys.stderr.write(f"rendering {s} at {pitch:g} deg ...\n")
            write_scene(out, default_rig(pitch), GEOMETRY, s, frames,
                        np.random.default_rng(7), fmt="jpg")


def _calibrated(root: Path, pitch: float) -> Calibration:
    """Commission a train for the rig at this pitch with the tools, as an operator would (demo's steps)."""
    work = root / f"calib-pitch{pitch:g}"
    train = work / "fleet" / "trains" / "BENCH-1.yaml"
    if not train.exists():
        shutil.rmtree(work, ignore_errors=True)
        work.mkdir(parents=True)
        shutil.copytree("fleet_configs", work / "fleet")
        april = "fleet_configs/targets/aprilgrid-6x6.yaml"
        bin_ = Path(sys.executable).parent
        for cmd in (
            ["fleet", "new", "BENCH-1", "--stock", "mtr-m-train-twl", "--height-above-rail-m", "3.5", "--fleet", work / "fleet"],
            ["fleet", "set", "BENCH-1", f"mounting.nominal_pitch_deg={pitch}", "--fleet", work / "fleet"],
            ["synth", "calib", "--target", april, "--kind", "intrinsics", "--views", "16", "--bad-views", "3", "--seed", "1",
             "--pitch-deg", pitch, "--out", work / "intrinsics"],
            ["synth", "calib", "--target", april, "--kind", "plumb", "--views", "8", "--seed", "2", "--pitch-deg", pitch,
             "--out", work / "plumb"],
            ["calib", "intrinsics", work / "intrinsics", "--target", april, "--train-config", train, "--lens-mm", "13.16",
             "--pixel-um", "4.46"],
            ["calib", "check-pitch", work / "plumb", "--target", april, "--train-config", train, "--board", "plumb", "--write"],
        ):
            sys.stderr.write(f"commissioning at {pitch:g} deg: {cmd[0]} {cmd[1]} ...\n")
            subprocess.run([str(bin_ / cmd[0]), *map(str, cmd[1:])], check=True, stdout=subprocess.DEVNULL)
    return calibration_of(load_train(train).model, str(train))


def _run(est: Estimator, files: list[str]):
    results, times = [], []
    for f in files:
        t0 = time.perf_counter()
        img = cv2.imread(f)
        result = est.process(img)
        times.append(time.perf_counter() - t0)
        results.append(result.record(source=f))
    return results, times


def _throughput(est: Estimator, files: list[str], workers: int = 2, repeat: int = 4) -> float:
    """Frames per second of ``estimate run``'s loop with ``workers`` processes, decode included, once running."""
    with tempfile.TemporaryDirectory() as tmp:
        rates = [run_frames(est, iter_frames(files * repeat, defer_images=True), Path(tmp) / "r.jsonl",
                            workers=workers)["timings"]["frames_per_s_running"]
                 for _ in range(3)]
    return float(np.median(rates))


def honesty_text(r: dict, sep: str = " · ") -> str:
    """A scene's sigma consistency (``estimator.evaluate.sigma_consistency``): the share's range were the
    sigmas honest, ``sep``, and the bands' RMS normalized error with its 95 % interval for honest sigmas."""
    if "band_z_rms" not in r:
        return "-"
    (a, b), (c, d) = r["within_2_sigma_honest_90"], r["band_z_rms_95"]
    return f"{a:.2f}-{b:.2f}{sep}{r['band_z_rms']:.2f} ({c:.2f}-{d:.2f})"


def pooled_text(scores) -> str:
    """The sigma target's reading over several scenes (``estimator.evaluate.pooled_sigma``), one line."""
    r = pooled_sigma(scores)
    if "band_z_rms" not in r:
        return "no sigmas"
    return (f"within 2 sigma {r['within_2_sigma']:.3f} of {r['samples']} samples in {r['bands']} bands "
            f"(if honest, 5-95 %: {honesty_text(r, sep='; band z RMS ')})")


def _row_text(r: dict) -> str:
    a, b, c = r["seed"], r["ours"], r["ours-calib"]
    f = lambda d, k, fmt: format(d[k], fmt) if d.get(k) is not None else "-"
    return (f"| {r['scene']} | {r['pitch_deg']:g} | {PAPER_RMSE_M[r['scene']]:.3f} | {f(a, 'rmse_m', '.3f')} / {f(a, 'bias_m', '+.3f')} "
            f"| {f(b, 'rmse_m', '.3f')} / {f(b, 'bias_m', '+.3f')} | {f(b, 'median_abs_error_m', '.3f')} / {f(b, 'p95_abs_error_m', '.3f')} "
            f"| {f(c, 'rmse_m', '.3f')} / {f(c, 'bias_m', '+.3f')} "
            f"| {b['coverage']:.3f} | {b['recall']:.3f} | {b['false_positives']} | {f(b, 'within_2_sigma', '.3f')} / {f(c, 'within_2_sigma', '.3f')} "
            f"| {honesty_text(b)} "
            f"| {b['miou']:.3f} / {b['mpa']:.3f} / {b['mask_ap50']:.3f} | {a['fps']:.1f} / {b['fps']:.1f} | {r['fps_workers']:.1f} |")


#: Issue 5's range targets: (RMSE at most, |bias| under or None) for scenes whose ranges lie within 50 m
#: (the 8 deg rig, 15-45 m) and from 50 to 100 m (the 5 deg rig, 45-100 m).
RANGE_TARGETS_M = {8.0: (0.15, 0.05), 5.0: (0.5, None)}
COVERAGE_MIN, RECALL_MIN = 0.95, 0.98  # issue 5
SIGMA_SHARE = (0.90, 0.98)  # issue 5: share of samples with |error| < 2 sigma
FPS_MIN, MEMORY_MAX_MB = 30.0, 500.0  # issue 5: 2 cores, decode included, annotation off


def range_targets(label: str, pitch_deg: float, r: dict, source: str = "issue 5") -> list[Target]:
    """Issue 5's per-scene targets on one scene's ``SceneScore.summary()`` ``r``; ``label`` names the scene and run."""
    rmse_max, bias_max = RANGE_TARGETS_M[pitch_deg]
    span = "within 50 m" if pitch_deg == 8.0 else "50-100 m"
    out = [Target(f"{label}: range RMSE ({span})", r.get("rmse_m"), "<=", rmse_max, "m", source)]
    if bias_max is not None:
        out.append(Target(f"{label}: |bias| ({span})", abs(r["bias_m"]) if r.get("bias_m") is not None else None,
                          "<", bias_max, "m", source))
    out += [Target(f"{label}: coverage", r.get("coverage"), ">=", COVERAGE_MIN, "", source),
            Target(f"{label}: recall", r.get("recall"), ">=", RECALL_MIN, "", source),
            Target(f"{label}: false positives", r.get("false_positives"), "==", 0, "", source, "d")]
    return out


def sigma_target(label: str, pooled: dict, source: str = "issue 5") -> Target:
    """The sigma target read over a benchmark's samples (``estimator.evaluate.pooled_sigma``)."""
    return Target(f"{label}: share of samples within 2 sigma ({pooled.get('samples', 0)} samples)",
                  pooled.get("within_2_sigma"), "in", SIGMA_SHARE, "", source)


def targets_of(rows: list[dict], pooled_true: dict, memory_mb: float) -> list[Target]:
    out = []
    for r in rows:
        scene = f"{r['scene']} {r['pitch_deg']:g} deg"
        out += range_targets(f"{scene}, true intrinsics", r["pitch_deg"], r["ours"])
        out += range_targets(f"{scene}, calibrated with `calib`", r["pitch_deg"], r["ours-calib"])
    out.append(sigma_target(f"all {len(rows)} scenes, true intrinsics", pooled_true))
    out += [Target(f"{r['scene']} {r['pitch_deg']:g} deg: frames/s, `estimate run --workers 2`", r["fps_workers"], ">=",
                   FPS_MIN, "frames/s", "issue 5", ".1f") for r in rows]
    out.append(Target("peak memory of the ranging process", memory_mb, "<", MEMORY_MAX_MB, "MB", "issue 5", ".0f"))
    return out


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--frames", type=int, default=40)
    ap.add_argument("--data", type=Path, default=Path("out/bench-estimator"))
    ap.add_argument("--prepare-only", action="store_true", help=argparse.SUPPRESS)
    add_readme_flag(ap)
    args = ap.parse_args()
    if args.prepare_only:  # rendering and commissioning, in a process of their own (peak memory below is ranging's)
        _render(args.data, args.frames)
        for pitch in (8.0, 5.0):
            _calibrated(args.data, pitch)
        return 0
    subprocess.run([sys.executable, __file__, "--prepare-only", "--frames", str(args.frames), "--data", str(args.data)],
                   check=True)
    cv2.setNumThreads(2)
    rows = []
    speed = {m: [] for m in METHODS}
    pooled = {"true": [], "calib": []}  # the SceneScores of ours, for the sigma target over all scenes
    for pitch in (8.0, 5.0):
        rig = default_rig(pitch)
        cals = {"true": Calibration(rig.camera, rig.pitch_rad, rig.roll_rad), "calib": _calibrated(args.data, pitch)}
        for s in SCENES:
            d = args.data / f"pitch{pitch:g}" / s
            files = sorted(glob.glob(str(d / "frame_*.jpg")))
            row = {"scene": s, "pitch_deg": pitch}
            for name, (edges, model) in METHODS.items():
                est = Estimator(EstimatorSettings(cals["true"], STOCK, edge_method=edges, range_model=model), ClassicalSegmenter())
                passes = [_run(est, files) for _ in range(3)]
                fps = [len(files) / sum(t) for _, t in passes]
                speed[name].append(float(np.median(fps)))
                sc = scene_score(d / "truth.jsonl", passes[0][0])
                row[name] = sc.summary()
                row[name]["fps"] = float(np.median(fps))
                if name == "ours":
                    pooled["true"].append(sc)
            est = Estimator(EstimatorSettings(cals["calib"], STOCK), ClassicalSegmenter())
            sc = scene_score(d / "truth.jsonl", _run(est, files)[0])
            row["ours-calib"] = sc.summary()
            pooled["calib"].append(sc)
            row["fps_workers"] = _throughput(est, files)
            rows.append(row)
    lines = ["| scene | pitch | paper RMSE (real data) | seed method RMSE / bias | ours RMSE / bias | ours median / p95 abs "
             "| ours, calibrated with `calib`: RMSE / bias | coverage | recall | FP | within 2 sigma (true / calib) "
             "| true: within 2 sigma if honest (5-95 %) · band z RMS (honest 95 %) "
             "| MIoU / MPA / mask AP50 | fps seed / ours (1 process) | fps ours, `estimate run --workers 2` |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    lines += [_row_text(r) for r in rows]
    mean = lambda m: float(np.mean([r[m]["rmse_m"] for r in rows if "rmse_m" in r[m]]))
    memory_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    lines += ["",
              f"mean RMSE: paper {np.mean(list(PAPER_RMSE_M.values())):.3f} m (real data), seed method here {mean('seed'):.3f} m, "
              f"ours {mean('ours'):.3f} m (true intrinsics), {mean('ours-calib'):.3f} m (calibrated with calib)  ",
              f"sigmas over all {len(rows)} scenes (ours): true intrinsics: {pooled_text(pooled['true'])}; "
              f"calibrated with calib: {pooled_text(pooled['calib'])}  ",
              f"frames/s (JPEG decode included, median over scenes): seed {np.median(speed['seed']):.1f}, ours {np.median(speed['ours']):.1f}, "
              f"ours with 2 workers {np.median([r['fps_workers'] for r in rows]):.1f}  ",
              f"peak memory of the ranging process: {memory_mb:.0f} MB"]
    text = "\n".join(lines)
    print(text, flush=True)
    targets = targets_of(rows, pooled_sigma(pooled["true"]), memory_mb)
    return finish("bench_estimator", text, targets, readme=not args.no_readme,
                  note=f"{args.frames} JPEG frames a scene, classical segmenter, 2 cores")


if __name__ == "__main__":
    sys.exit(main())
