"""Calibration accuracy and speed on rendered sessions of the default rig, beside plain OpenCV.

For each target type, sessions of 24 views (boards 2.5-4.5 m away, tilted up to
35 deg): errors of fx, fy (relative) and of the principal point (px), each
against its reported standard deviation; a hand-held session with corrupt views
(bowed board, rolling shutter, motion blur, defocus); a Monte Carlo over
re-rendered sessions (reported sigma vs empirical spread); pitch and roll from
8 plumb-board views and the horizon row they imply. Beside it, in the same
process on the same images, a plain OpenCV script (find corners, cornerSubPix,
calibrateCamera with its default model) and both wall times.

    .venv/bin/python benchmarks/bench_calib.py [--monte-carlo N (default 20; 0 skips it)] [--json] [--no-readme]

Targets (issue 4), judged at the end (``targets_of``; exit code 3 when one is
missed; the results and the target table go into this benchmark's block of
benchmarks/README.md unless ``--no-readme``):

- every session: each of fx, fy, cx, cy within 3 of its reported sigmas;
- clean sessions of the 11x8 checkerboard, ChArUco and AprilGrid: fx and fy
  within 0.05 %, cx and cy each within 1.5 px (the small 9x6 checkerboard is
  reported beside them, not judged: the checkerboard type is judged on the
  11x8, which docs/how-to-calibrate.md recommends);
- hand-held sessions: fx within 0.1 %, cx and cy each within 2 px, every
  corrupt view rejected (or never detected);
- the reported sigmas of fx and cy within a factor 1.5 of the spread over the
  Monte Carlo's re-rendered sessions (``--monte-carlo 0`` leaves them not
  measured: missed);
- pitch and roll within 0.02 deg from 8 plumb views, the horizon row within 0.5 px;
- beside the plain OpenCV script: at least as accurate on clean sessions (read
  here as: ours' error, worst of fx fy cx cy, exceeds the plain script's by at
  most one of ours' reported sigmas), clearly better on hand-held ones (ours'
  fx error and principal-point error below the plain script's), wall time at
  most 2 x the plain script's (each the median of ``--timing-rounds`` runs,
  interleaved; default 3).
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

from calib.captures import detect_views, gather_captures
from calib.commission import run_intrinsics
from calib.config.files import load_target
from calib.pitch import measure_pitch
from calib.targets import target_geometry
from sim.calibration import write_session
from sim.rig import default_rig

sys.path.insert(0, str(Path(__file__).parent))
from targets import Target, add_readme_flag, finish  # noqa: E402

FLEET = Path("fleet_configs/targets")
BOARDS = ("checkerboard-9x6", "checkerboard-11x8", "charuco-10x7", "aprilgrid-6x6")
LABELS = {"checkerboard-9x6": "checkerboard 9x6", "checkerboard-11x8": "checkerboard 11x8", "charuco-10x7": "ChArUco 10x7",
          "aprilgrid-6x6": "AprilGrid 6x6"}
CLEAN_JUDGED = ("checkerboard-11x8", "charuco-10x7", "aprilgrid-6x6")  # issue 4's 0.05 % / 1.5 px on clean sessions
RIG = default_rig()
TRUTH = RIG.camera


def plain_opencv(images: list[Path], target) -> dict:
    """What most people run: classic detection + cornerSubPix + calibrateCamera, every view kept."""
    geo = target_geometry(target)
    obj, img = [], []
    t0 = time.perf_counter()
    for p in images:
        g = cv2.imread(str(p), cv2.IMREAD_GRAYSCALE)
        if target.target_type == "checkerboard":
            ok, c = cv2.findChessboardCorners(g, (target.targetCols, target.targetRows), flags=cv2.CALIB_CB_ADAPTIVE_THRESH)
            if not ok:
                continue
            c = cv2.cornerSubPix(g, c, (5, 5), (-1, -1), (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_COUNT, 30, 1e-3))
            obj.append(geo.corners_m.astype(np.float32))
            img.append(c.reshape(-1, 2))
        else:  # the plain ArUco/AprilTag route: OpenCV's own tag corners, no extra refinement
            params = cv2.aruco.DetectorParameters()
            params.markerBorderBits = getattr(target, "tagBorderBits", 1)
            from calib.targets import APRILTAG_DICTIONARY, charuco_board

            if target.target_type == "charuco":
                det = cv2.aruco.CharucoDetector(charuco_board(target))
                cc, ids, _, _ = det.detectBoard(g)
                if ids is None or len(ids) < 8:
                    continue
                obj.append(geo.corners_m[ids.ravel()].astype(np.float32))
                img.append(cc.reshape(-1, 2))
            else:
                det = cv2.aruco.ArucoDetector(cv2.aruco.getPredefinedDictionary(APRILTAG_DICTIONARY), params)
                corners, ids, _ = det.detectMarkers(g)
                if ids is None or len(ids) < 2:
                    continue
                cid = np.concatenate([4 * int(k) + np.arange(4) for k in ids.ravel() if k < 36])
                q = np.concatenate([c.reshape(4, 2) for c, k in zip(corners, ids.ravel()) if k < 36])
                lut = {int(k): i for i, k in enumerate(geo.corner_ids)}
                obj.append(geo.corners_m[[lut[int(k)] for k in cid]].astype(np.float32))
                img.append(q.astype(np.float32))
    rms, K, dist, _, _ = cv2.calibrateCamera(obj, img, TRUTH.image_size_px, None, None)
    return {"fx": K[0, 0], "fy": K[1, 1], "cx": K[0, 2], "cy": K[1, 2], "rms_px": rms, "seconds": time.perf_counter() - t0}


def errors(c: dict, std: dict | None = None) -> dict:
    out = {"fx_rel": c["fx"] / TRUTH.fx - 1, "fy_rel": c["fy"] / TRUTH.fy - 1,
           "cx_px": c["cx"] - TRUTH.cx, "cy_px": c["cy"] - TRUTH.cy}
    if std:
        out["z"] = {k: (c[k] - getattr(TRUTH, k)) / max(std[k], 1e-12) for k in ("fx", "fy", "cx", "cy")}
    return out


def ours(images: list[Path], target) -> tuple[dict, dict, list, float]:
    t0 = time.perf_counter()
    res, skipped, _, _ = run_intrinsics([str(p) for p in images], target, model=None, f_init_px=13.16 / 4.46 * 1000)
    dt = time.perf_counter() - t0
    c = res.solution.camera
    cam = {"fx": c.fx, "fy": c.fy, "cx": c.cx, "cy": c.cy, "rms_px": res.solution.rms_px, "model": res.solution.model}
    rejected = [Path(r["view"]).name for r in skipped + res.views_rejected]
    return cam, res.solution.std, rejected, dt


def _pp(e: dict) -> float:
    """The principal point's error as judged: the larger of |cx|, |cy| (px)."""
    return max(abs(e["cx_px"]), abs(e["cy_px"]))


def _px(e: dict, k: str) -> float:
    """An error of ``errors()`` in px: fx, fy from their relative errors."""
    return e[f"{k}_rel"] * getattr(TRUTH, k) if k in ("fx", "fy") else e[f"{k}_px"]


def targets_of(report: dict) -> list[Target]:
    """Issue 4's targets on this run's figures (see the module docstring)."""
    out = []
    for name, row in report["targets"].items():
        lab = LABELS[name]
        for kind, r in row.items():
            o, p = r["ours"], r["plain_opencv"]
            out.append(Target(f"{lab} {kind}: worst |error| / reported sigma of fx fy cx cy",
                              max(abs(z) for z in o["z"].values()), "<=", 3.0, "", "issue 4", ".2f"))
            if kind == "clean" and name in CLEAN_JUDGED:
                out.append(Target(f"{lab} clean: worst fx, fy error", 100 * max(abs(o["fx_rel"]), abs(o["fy_rel"])),
                                  "<=", 0.05, "%", "issue 4", ".3f"))
                out.append(Target(f"{lab} clean: worst cx, cy error", _pp(o), "<=", 1.5, "px", "issue 4", ".2f"))
            if kind == "clean":
                excess = max((abs(_px(o, k)) - abs(_px(p, k))) / o["std"][k] for k in ("fx", "fy", "cx", "cy"))
                out.append(Target(f"{lab} clean: ours' error beyond the plain script's, worst of fx fy cx cy, in ours' sigmas",
                                  excess, "<=", 1.0, "sigma", "issue 4", ".2f"))
            else:
                out.append(Target(f"{lab} hand-held: fx error", 100 * abs(o["fx_rel"]), "<=", 0.1, "%", "issue 4", ".3f"))
                out.append(Target(f"{lab} hand-held: worst cx, cy error", _pp(o), "<=", 2.0, "px", "issue 4", ".2f"))
                out.append(Target(f"{lab} hand-held: corrupt views not rejected (of {len(o['corrupt_views'])})",
                                  len(set(o["corrupt_views"]) - set(o["corrupt_rejected"])) if o["corrupt_views"] else None,
                                  "==", 0, "", "issue 4", "d"))
                out.append(Target(f"{lab} hand-held: fx error, ours below the plain script's",
                                  100 * abs(o["fx_rel"]), "<", 100 * abs(p["fx_rel"]), "%", "issue 4", ".3f"))
                out.append(Target(f"{lab} hand-held: worst cx, cy error, ours below the plain script's",
                                  _pp(o), "<", _pp(p), "px", "issue 4", ".2f"))
            out.append(Target(f"{lab} {kind}: wall time, ours / plain script", o["seconds"] / p["seconds"], "<=", 2.0, "x",
                              "issue 4", ".2f"))
    m = report["monte_carlo"] or {}
    for k in ("fx", "cy"):
        out.append(Target(f"Monte Carlo: {k} spread / reported sigma ({m.get('sessions', 0)} sessions)", m.get(f"{k}_ratio"),
                          "in", (1 / 1.5, 1.5), "", "issue 4", ".2f"))
    p = report["pitch"]
    out.append(Target(f"pitch error from {p['views_used']} plumb views", abs(p["pitch_error_deg"]), "<=", 0.02, "deg", "issue 4", ".4f"))
    out.append(Target(f"roll error from {p['views_used']} plumb views", abs(p["roll_error_deg"]), "<=", 0.02, "deg", "issue 4", ".4f"))
    out.append(Target("horizon row error", abs(p["horizon_error_px"]), "<=", 0.5, "px", "issue 4", ".2f"))
    return out


def _z_text(z: dict) -> str:
    return " ".join(f"{z[k]:+.1f}" for k in ("fx", "fy", "cx", "cy"))


def results_markdown(report: dict) -> str:
    """The run's results: one row a session, then the Monte Carlo and the pitch."""
    lines = ["| target | session | ours fx, fy error | ours cx, cy error | z (fx fy cx cy) | corrupt rejected | plain fx error "
             "| plain cx, cy error | ours s | plain s |", "|---|---|---|---|---|---|---|---|---|---|"]
    for name, row in report["targets"].items():
        for kind, r in row.items():
            o, p = r["ours"], r["plain_opencv"]
            rej = f"{len(o['corrupt_rejected'])}/{len(o['corrupt_views'])}" if o["corrupt_views"] else "-"
            lines.append(f"| {LABELS[name]} | {kind} | {100 * o['fx_rel']:+.3f} %, {100 * o['fy_rel']:+.3f} % "
                         f"| {o['cx_px']:+.2f}, {o['cy_px']:+.2f} px | {_z_text(o['z'])} "
                         f"| {rej} | {100 * p['fx_rel']:+.3f} % | {p['cx_px']:+.2f}, {p['cy_px']:+.2f} px "
                         f"| {o['seconds']:.2f} | {p['seconds']:.2f} |")
    m = report["monte_carlo"]
    if m:
        lines.append(f"\nMonte Carlo over {m['sessions']} re-rendered AprilGrid sessions: fx spread {m['fx_spread_px']:.2f} px "
                     f"against {m['fx_sigma_reported_px']:.2f} px reported (ratio {m['fx_ratio']:.2f}), cy {m['cy_spread_px']:.2f} "
                     f"against {m['cy_sigma_reported_px']:.2f} px ({m['cy_ratio']:.2f}).")
    else:
        lines.append("\nMonte Carlo: not run (`--monte-carlo 0`).")
    p = report["pitch"]
    lines.append(f"Pitch from {p['views_used']} plumb views with the true intrinsics: error {p['pitch_error_deg']:+.4f} deg "
                 f"(sigma {p['pitch_std_deg']:.4f}), roll {p['roll_error_deg']:+.4f} deg, horizon row {p['horizon_error_px']:+.2f} px.")
    return "\n".join(lines)


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--monte-carlo", type=int, default=20, help="re-rendered sessions (default 20; 0 skips it)")
    ap.add_argument("--timing-rounds", type=int, default=3, help="runs of each command per session for its wall time "
                    "(median; default 3)")
    ap.add_argument("--json", action="store_true", help="one JSON object on stdout (the tables on stderr)")
    add_readme_flag(ap)
    args = ap.parse_args()
    if args.timing_rounds < 1:
        ap.error("--timing-rounds: at least 1")
    mc = args.monte_carlo
    report = {"rig": RIG.as_dict(), "targets": {}, "statistic": "per session; Monte Carlo: spread over sessions"}
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        for name in BOARDS:
            t = load_target(FLEET / f"{name}.yaml").model
            row = {}
            for kind, bad in (("clean", 0), ("hand-held", 5)):
                d = tmp / f"{name}-{kind}"
                recs = write_session(d, RIG, t, "intrinsics", 24, np.random.default_rng(11), bad_views=bad)
                imgs = sorted(d.glob("view_*.png"))
                cam, std, rejected, dt = ours(imgs, t)
                plain = plain_opencv(imgs, t)
                # wall times: the median of TIMING_ROUNDS runs of each, interleaved (the machine is shared and noisy)
                t_ours, t_plain = [dt], [plain["seconds"]]
                for _ in range(args.timing_rounds - 1):
                    t_ours.append(ours(imgs, t)[3])
                    t_plain.append(plain_opencv(imgs, t)["seconds"])
                dt, plain["seconds"] = float(np.median(t_ours)), float(np.median(t_plain))
                corrupt = [r["file"] for r in recs if r["defects"]]
                row[kind] = {"ours": {**errors(cam, std), "std": {k: std[k] for k in ("fx", "fy", "cx", "cy")}, "rms_px": cam["rms_px"], "model": cam["model"], "seconds": dt,
                                      "rejected": rejected, "corrupt_views": corrupt,
                                      "corrupt_rejected": sorted(set(corrupt) & set(rejected))},
                             "plain_opencv": {**errors(plain), "rms_px": plain["rms_px"], "seconds": plain["seconds"]}}
            report["targets"][name] = row
            print(f"{name}: done", file=sys.stderr)
        # Monte Carlo: the reported sigma against the spread over re-rendered sessions
        t = load_target(FLEET / "aprilgrid-6x6.yaml").model
        fx, cy, sfx, scy = [], [], [], []
        for i in range(mc if mc >= 2 else 0):
            d = tmp / f"mc{i}"
            write_session(d, RIG, t, "intrinsics", 24, np.random.default_rng(1000 + i))
            cam, std, _, _ = ours(sorted(d.glob("view_*.png")), t)
            fx.append(cam["fx"]), cy.append(cam["cy"]), sfx.append(std["fx"]), scy.append(std["cy"])
            print(f"monte carlo {i + 1}/{mc}", file=sys.stderr)
        report["monte_carlo"] = None if mc < 2 else {"sessions": mc, "fx_spread_px": float(np.std(fx, ddof=1)), "fx_sigma_reported_px": float(np.median(sfx)),
                                 "cy_spread_px": float(np.std(cy, ddof=1)), "cy_sigma_reported_px": float(np.median(scy)),
                                 "fx_ratio": float(np.std(fx, ddof=1) / np.median(sfx)),
                                 "cy_ratio": float(np.std(cy, ddof=1) / np.median(scy)),
                                 "note": "poses differ from session to session, so the spread also holds pose variation"}
        # pitch from 8 plumb views with the true intrinsics
        d = tmp / "plumb"
        write_session(d, RIG, t, "plumb", 8, np.random.default_rng(5))
        views, _, _, _, _ = detect_views(gather_captures([str(d)]), t)
        p = measure_pitch(views, TRUTH, "plumb")
        true_horizon = TRUTH.cy - TRUTH.fy * np.tan(RIG.pitch_rad)
        report["pitch"] = {"pitch_error_deg": p.pitch_deg - RIG.pitch_deg, "roll_error_deg": p.roll_deg - RIG.roll_deg,
                           "pitch_std_deg": p.pitch_std_deg, "horizon_error_px": p.horizon_row_px - true_horizon,
                           "views_used": len(p.views_used)}
    text = results_markdown(report)
    targets = targets_of(report)
    stream = sys.stderr if args.json else sys.stdout
    print(text, file=stream)
    note = (f"24-view sessions of the default rig, seed 11; hand-held: 5 of the 24 views corrupt; wall times the median of "
            f"{args.timing_rounds} runs each; " + (f"Monte Carlo over {mc} sessions" if mc >= 2 else "no Monte Carlo"))
    code = finish("bench_calib", text, targets, readme=not args.no_readme, out=stream, note=note)
    if args.json:
        print(json.dumps({**report, "targets": [t.as_dict() for t in targets], "exit_code": code}, default=float))
    return code


if __name__ == "__main__":
    sys.exit(main())
