"""Learned segmenter benchmark: the shipped model in the estimator, beside the classical segmenter.

    .venv/bin/python benchmarks/bench_learned.py [--model DIR] [--data DIR] [--heldout DIR] [--no-readme]

1. The estimator benchmark's eight scenes (``bench_estimator.py`` renders them
   into ``--data``; rendered here when missing), true intrinsics: range RMSE and
   bias, coverage, recall, false positives, sigmas within 2 sigma, and the
   segmentation scores (MIoU, MPA, mask AP50) of the ranged bands' outlines, as
   ``estimate eval`` scores them; frames per second (JPEG decode included):
   one process, frame after frame (the ranging latency, the network on 2
   threads), and ``estimate run``'s loop in one process (pipelined: the next
   frame segmented while this one is ranged) and with 2 workers, the network
   on one thread as ``estimate run`` builds it.
2. Held-out rendered frames: the test splits of the shipped model's training
   set (``make model-data``: 4 x 100 frames the network never saw, ranges
   10-150 m, every lighting case, empty frames), pooled: the same scores, and
   the segmenter's own masks before the geometry.

3. The network's own band map (thresholded, upsampled to the frame) on the
   held-out frames: band-pixel recall by distance to the frame's left and right
   borders (what the mirrored input margin is for; ``MODEL_CARD.md``).

Segmentation scores come twice: of what ``estimate run`` writes (the ranged
bands' outlines over the columns that could be ranged, and the unranged
bands cut by the frame's border) and of the segmenter's own masks (the
paper's MIoU and MPA are its network's; without the small bands the
classical second look adds where the network saw nothing, which only the
geometry's checks make detections).

Targets (issues 6 and 5; ``targets_of``), for the learned segmenter, judged
at the end (exit code 3 when one is missed; the results and the target table
go into this benchmark's block of benchmarks/README.md unless
``--no-readme``): MIoU at least 0.95 and MPA at least 0.985 of what ``estimate
run`` writes (the ranged bands' outlines and the unranged bands), in every
scene and on the held-out frames; recall at least 0.98 in the glare and
windows-only scenes (issue 6; issue 5's recall target below asks it of every
scene); no false positives in the held-out empty frames (issue 6) nor in the
scenes; issue 5's per-scene range targets (``bench_estimator.range_targets``)
and its sigma target over all scenes' samples. The segmenter's own masks are
printed beside, not judged. Held-out data missing (``make model-data`` renders
it): its targets are not measured, which is missed.
"""

from __future__ import annotations

import argparse
import glob
import sys
from pathlib import Path

import cv2
import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from bench_estimator import (SCENES, STOCK, _render, _run, _throughput, honesty_text, pooled_text,  # noqa: E402
                             range_targets, sigma_target)
from targets import Target, add_readme_flag, finish  # noqa: E402

from estimator.bandgeometry import Calibration  # noqa: E402
from estimator.evaluate import SceneScore, pooled_sigma, read_jsonl, scene_score, score_scene, truth_camera  # noqa: E402
from estimator.learned import SHIPPED_MODEL_DIR, ModelSegmenter  # noqa: E402
from estimator.pipeline import Estimator, EstimatorSettings  # noqa: E402
from estimator.segment import ClassicalSegmenter  # noqa: E402
from sim.rig import default_rig  # noqa: E402

MIOU_MIN, MPA_MIN = 0.95, 0.985  # issue 6: MIoU and MPA on the benchmark scenes and held-out rendered frames
RECALL_SCENES = ("glare", "windows-only")  # issue 6: instance recall at least 0.98 in these
RECALL_MIN = 0.98


def mask_detections(instances) -> list[dict]:
    """A segmenter's own instances as detections to score: each mask's outline (hull), before any geometry.

    Not the second look's (``Instance.second_look``): those are candidates the geometry checks, not the network's.
    """
    return [{"polygon": i.polygon_px.tolist(), "score": i.score, "samples": []} for i in instances if not i.second_look]


def _fmt(d: dict, k: str, spec: str) -> str:
    return format(d[k], spec) if d.get(k) is not None else "-"


def _scenes(data: Path, segmenters: dict, run_segmenters: dict) -> tuple[list[str], list[dict], dict]:
    """The scenes' table rows (printed as they come), each scene's summary per segmenter, and the pooled sigmas."""
    lines = []

    def emit(line: str = "") -> None:
        print(line, flush=True)
        lines.append(line)

    emit("| scene | pitch | segmenter | RMSE / bias (m) | coverage | recall | FP | within 2 sigma "
          "| within 2 sigma if honest (5-95 %) · band z RMS (honest 95 %) | ranged bands: MIoU / MPA / mask AP50 | segmenter masks: MIoU / MPA / mask AP50 | fps (1 process) "
          "| fps (`estimate run`, 1 process) | fps (`estimate run`, 2 workers) |")
    emit("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    rows = []
    pooled = {name: [] for name in segmenters}  # each segmenter's SceneScores, for the sigma target over all scenes
    for pitch in (8.0, 5.0):
        rig = default_rig(pitch)
        cal = Calibration(rig.camera, rig.pitch_rad, rig.roll_rad)
        for s in SCENES:
            d = data / f"pitch{pitch:g}" / s
            files = sorted(glob.glob(str(d / "frame_*.jpg")))
            # `estimate run` builds its network on one thread (beside the geometry, or one per worker)
            settings = EstimatorSettings(cal, STOCK, camera_height_above_rail_m=rig.height_above_rail_m)
            run_estimators = {name: Estimator(settings, rs) for name, rs in run_segmenters.items()}
            for name, seg in segmenters.items():
                est = Estimator(settings, seg)
                results, times = _run(est, files)
                sc = scene_score(d / "truth.jsonl", results)
                pooled[name].append(sc)
                r = sc.summary()
                rows.append({"scene": s, "pitch_deg": pitch, "segmenter": name, "summary": r})
                m = score_scene(d / "truth.jsonl", [{"source": f, "detections": mask_detections(seg.segment(cv2.imread(f)))}
                                                    for f in files])
                emit(f"| {s} | {pitch:g} | {name} | {_fmt(r, 'rmse_m', '.3f')} / {_fmt(r, 'bias_m', '+.3f')} "
                      f"| {_fmt(r, 'coverage', '.3f')} | {_fmt(r, 'recall', '.3f')} | {r['false_positives']} "
                      f"| {_fmt(r, 'within_2_sigma', '.3f')} | {honesty_text(r)} | {r['miou']:.3f} / {r['mpa']:.3f} / {_fmt(r, 'mask_ap50', '.3f')} "
                      f"| {m['miou']:.3f} / {m['mpa']:.3f} / {_fmt(m, 'mask_ap50', '.3f')} "
                      f"| {len(files) / sum(times):.1f} | {_throughput(run_estimators[name], files, workers=1):.1f} "
                      f"| {_throughput(run_estimators[name], files):.1f} |")
    emit()
    for name, scores in pooled.items():
        emit(f"sigmas over all {len(scores)} scenes, {name}: {pooled_text(scores)}  ")
    return lines, rows, {name: pooled_sigma(scores) for name, scores in pooled.items()}


def _heldout(root: Path, segmenters: dict) -> tuple[list[str], dict]:
    """The held-out table's lines (printed too) and each (segmenter, "ranged" | "masks") summary; ``{}`` without data."""
    parts = sorted(p for p in root.glob("part*") if (p / "truth.jsonl").is_file())
    if not parts:
        line = f"(no held-out data under {root}: `make model-data` renders it)"
        print("\n" + line)
        return ["", line], {}
    scores = {(n, k): SceneScore(f"{n}-{k}") for n in segmenters for k in ("ranged", "masks")}
    n_frames = 0
    for part in parts:
        truth = [t for t in read_jsonl(part / "truth.jsonl") if t["file"].startswith("images/test/")]
        n_frames += len(truth)
        cam, pitch, roll = truth_camera(truth[0])
        cal = Calibration(cam, pitch, roll)
        for name, seg in segmenters.items():
            est = Estimator(EstimatorSettings(cal, STOCK, camera_height_above_rail_m=truth[0]["camera"]["height_above_rail_m"]), seg)
            for t in truth:
                img = cv2.imread(str(part / t["file"]))
                instances = est.segment(img)  # once: scored as they are, and ranged
                scores[name, "ranged"].add_frame(t, est.range(img, instances).record(source=t["file"]), part)
                scores[name, "masks"].add_frame(t, {"source": t["file"], "detections": mask_detections(instances)}, part)
    lines = ["", f"held-out rendered frames: {n_frames} (test splits of {', '.join(p.name for p in parts)} under {root})", ""]
    lines.append("| segmenter | scored | MIoU | MPA | mask AP50 | recall | FP (in empty frames) | RMSE / bias (m) | within 2 sigma "
          "| within 2 sigma if honest (5-95 %) · band z RMS (honest 95 %) |")
    lines.append("|---|---|---|---|---|---|---|---|---|---|")
    summaries = {}
    for (name, kind), sc in scores.items():
        r = summaries[name, kind] = sc.summary()
        ranged = kind == "ranged"
        lines.append(f"| {name} | {'ranged bands' if ranged else 'segmenter masks'} | {r['miou']:.4f} | {r['mpa']:.4f} "
              f"| {_fmt(r, 'mask_ap50', '.3f')} | {_fmt(r, 'recall', '.3f')} "
              f"| {r['false_positives']} ({r['false_positives_in_empty_frames']}) "
              f"| {(_fmt(r, 'rmse_m', '.3f') + ' / ' + _fmt(r, 'bias_m', '+.3f')) if ranged else '-'} "
              f"| {_fmt(r, 'within_2_sigma', '.3f') if ranged else '-'} | {honesty_text(r) if ranged else '-'} |")
    print("\n".join(lines), flush=True)
    return lines, summaries


BORDER_BINS_PX = (0, 16, 32, 64, 128, 100000)


def _border_recall(root: Path, seg: ModelSegmenter) -> list[str]:
    """Band-pixel recall of the network's map by distance to the left and right borders, held-out frames."""
    tp, tot = np.zeros(len(BORDER_BINS_PX) - 1), np.zeros(len(BORDER_BINS_PX) - 1)
    for part in sorted(p for p in root.glob("part*") if (p / "truth.jsonl").is_file()):
        for t in read_jsonl(part / "truth.jsonl"):
            if not t["file"].startswith("images/test/") or not t["instances"]:
                continue
            img = cv2.imread(str(part / t["file"]))
            truth = cv2.imread(str(part / t["mask"]), cv2.IMREAD_UNCHANGED) > 0
            band, _ = seg.maps(img)
            got = cv2.resize(band, (img.shape[1], img.shape[0]), interpolation=cv2.INTER_LINEAR) > seg.threshold
            u = np.arange(truth.shape[1])
            k = np.digitize(np.minimum(u, u[-1] - u), BORDER_BINS_PX) - 1
            for b in range(len(tot)):
                m = truth[:, k == b]
                tot[b] += m.sum()
                tp[b] += (m & got[:, k == b]).sum()
    if not tot.sum():
        return []
    lines = ["", f"network band-pixel recall by distance to the left and right borders (held-out frames, margin "
             f"{seg.margin_px[0]} / {seg.margin_px[1]} input px):", "",
             "| " + " | ".join(f"{a}-{b} px" if b < 100000 else f"{a}+ px" for a, b in zip(BORDER_BINS_PX, BORDER_BINS_PX[1:])) + " |",
             "|" + "---|" * len(tot),
             "| " + " | ".join(f"{tp[b] / max(tot[b], 1):.3f}" for b in range(len(tot))) + " |"]
    print("\n".join(lines), flush=True)
    return lines


def targets_of(rows: list[dict], pooled: dict | None, heldout: dict | None, seg: str = "learned") -> list[Target]:
    """Issue 6's targets (and issue 5's through the learned segmenter) on this run's figures.

    ``rows``: the scenes' summaries (``_scenes``); ``pooled``: each segmenter's pooled sigmas; ``heldout``: the held-out
    summaries (``_heldout``; ``{}`` when there was no data: those targets are not measured). ``None``: that part was
    not run (``--skip-scenes``), so it has no targets.
    """
    out = []
    for row in (r for r in rows if r["segmenter"] == seg):
        r, label = row["summary"], f"{row['scene']} {row['pitch_deg']:g} deg, {seg}"
        out += [Target(f"{label}: MIoU (`estimate run`'s bands)", r.get("miou"), ">=", MIOU_MIN, "", "issue 6"),
                Target(f"{label}: MPA (`estimate run`'s bands)", r.get("mpa"), ">=", MPA_MIN, "", "issue 6")]
        if row["scene"] in RECALL_SCENES:
            out.append(Target(f"{label}: instance recall", r.get("recall"), ">=", RECALL_MIN, "", "issue 6"))
        out += range_targets(label, row["pitch_deg"], r, source="issue 5 (via issue 6)")
    if pooled is not None:
        out.append(sigma_target(f"all scenes, {seg}", pooled.get(seg, {}), source="issue 5 (via issue 6)"))
    if heldout is not None:
        r = heldout.get((seg, "ranged"), {})
        out += [Target(f"held-out frames, {seg}: MIoU (`estimate run`'s bands)", r.get("miou"), ">=", MIOU_MIN, "", "issue 6", ".4f"),
                Target(f"held-out frames, {seg}: MPA (`estimate run`'s bands)", r.get("mpa"), ">=", MPA_MIN, "", "issue 6", ".4f"),
                Target(f"held-out frames, {seg}: false positives in empty frames ({r.get('empty_frames', 0)} frames)",
                       r.get("false_positives_in_empty_frames"), "==", 0, "", "issue 6", "d")]
    return out


def _shown(path: Path) -> str:
    """A path as the README shows it: relative to the working directory when inside it."""
    try:
        return str(path.resolve().relative_to(Path.cwd().resolve()))
    except ValueError:
        return str(path)


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--model", type=Path, default=SHIPPED_MODEL_DIR)
    ap.add_argument("--data", type=Path, default=Path("out/bench-estimator"))
    ap.add_argument("--heldout", type=Path, default=Path("out/model-data-v2"))
    ap.add_argument("--skip-scenes", action="store_true", help="held-out frames only")
    add_readme_flag(ap)
    args = ap.parse_args()
    cv2.setNumThreads(2)
    segmenters = {"learned": ModelSegmenter(args.model, threads=2), "classical": ClassicalSegmenter()}
    lines, rows, pooled = [], [], None
    if not args.skip_scenes:
        _render(args.data, 40)
        lines, rows, pooled = _scenes(args.data, segmenters,
                                      {"learned": ModelSegmenter(args.model, threads=1), "classical": ClassicalSegmenter()})
    held_lines, heldout = _heldout(args.heldout, segmenters)
    lines += held_lines + _border_recall(args.heldout, segmenters["learned"])
    targets = targets_of(rows, pooled, heldout)
    return finish("bench_learned", "\n".join(lines), targets, readme=not args.no_readme,
                  note=f"model {_shown(args.model)}, scenes from {args.data}" + (" (skipped)" if args.skip_scenes else ""))


if __name__ == "__main__":
    sys.exit(main())
