"""Calibration accuracy and speed on rendered sessions of the default rig, beside plain OpenCV.

For each target type, sessions of 24 views (boards 2.5-4.5 m away, tilted up to
35 deg): errors of fx, fy (relative) and of the principal point (px), each
against its reported standard deviation; a hand-held session with corrupt views
(bowed board, rolling shutter, motion blur, defocus); a Monte Carlo over
re-rendered sessions (reported sigma vs empirical spread); pitch and roll from
8 plumb-board views and the horizon row they imply. Beside it, in the same
process on the same images, a plain OpenCV script (find corners, cornerSubPix,
calibrateCamera with its default model) and both wall times.

Issue 19 adds: every corner of clean views of each judged target against the
renderer's truth (beside plain cornerSubPix on the same detections); the tags found
in rendered oblique, dim and 16-bit AprilGrid views (beside ArUco alone); the pitch
measured with the intrinsics the clean AprilGrid session commissioned (its sigma from
the joint covariance); and a Monte Carlo per judged target over re-rendered sessions
of 12 views (rendered at 2 x 2): each parameter's z RMS (error / reported sigma, fx fy cx cy k1 k2) against
its 95 % interval for honest sigmas (chi-square with one degree per session).

    .venv/bin/python benchmarks/bench_calib.py [--monte-carlo N (default 30; 0 skips it)] [--json] [--no-readme]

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
- (issue 19) clean sessions of the three judged targets: fx and fy within 0.01 %,
  cx and cy each within 0.5 px; hand-held: fx within 0.05 %, cx and cy within 1 px;
  the pitch with the commissioned intrinsics within 0.01 deg; corner error on clean
  views at most 0.02 px RMS; at least 35 of 36 tags on each hard AprilGrid view; each
  parameter's z RMS over the Monte Carlo's sessions inside its honest 95 % interval
  (``--monte-carlo 0`` leaves them not measured: missed);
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

from scipy.stats import chi2

from calib.captures import detect_views, gather_captures
from calib.commission import run_intrinsics
from calib.config.files import load_target
from calib.covariance import intrinsic_vector
from calib.detect import detect_corners, to_gray8
from calib.pitch import measure_pitch
from calib.targets import APRILTAG_DICTIONARY, target_geometry
from sim.calibration import HARD_CONDITIONS, BoardTexture, hard_view, render_board_view, session_views, write_session
from sim.rig import default_rig

sys.path.insert(0, str(Path(__file__).parent))
from targets import Target, add_readme_flag, finish  # noqa: E402

FLEET = Path("fleet_configs/targets")
BOARDS = ("checkerboard-9x6", "checkerboard-11x8", "charuco-10x7", "aprilgrid-6x6")
LABELS = {"checkerboard-9x6": "checkerboard 9x6", "checkerboard-11x8": "checkerboard 11x8", "charuco-10x7": "ChArUco 10x7",
          "aprilgrid-6x6": "AprilGrid 6x6"}
CLEAN_JUDGED = ("checkerboard-11x8", "charuco-10x7", "aprilgrid-6x6")  # the judged targets (issues 4 and 19)
MC_PARAMS = ("fx", "fy", "cx", "cy", "k1", "k2")
MC_VIEWS = 12
MC_SUPERSAMPLING = 2  # the Monte Carlo's sessions rendered at 2 x 2 (rendering is its cost)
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


def corner_accuracy(target, views: int = 8, seed: int = 3) -> dict:
    """RMS corner error (px) on clean views against the renderer's truth: ours, and plain cornerSubPix
    (5 x 5 window) from the same starting corners as OpenCV's detectors give them."""
    tex = BoardTexture(target)
    rng = np.random.default_rng(seed)
    ours_e, plain_e = [], []
    for view in session_views(RIG, tex.geometry, "intrinsics", views, rng, partial_fraction=0.0):
        img, truth = render_board_view(RIG, view, tex, rng)
        d = detect_corners(img, target)
        if d.count == 0:
            continue
        e = d.q_px - truth["q_px"][d.ids]
        flip = target.target_type == "checkerboard" and np.median(np.linalg.norm(e, axis=1)) > 3
        true_q = (truth["q_px"][::-1] if flip else truth["q_px"])[d.ids]
        ours_e.append(d.q_px - true_q)
        start = np.round(true_q + rng.normal(0, 0.3, true_q.shape)).astype(np.float32)  # a detector's coarse corner
        plain = cv2.cornerSubPix(to_gray8(img), start.reshape(-1, 1, 2), (5, 5), (-1, -1),
                                 (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_COUNT, 30, 1e-3)).reshape(-1, 2)
        plain_e.append(plain - true_q)
    rms = lambda es: float(np.sqrt(np.mean(np.sum(np.concatenate(es) ** 2, axis=1)))) if es else float("nan")
    return {"ours_rms_px": rms(ours_e), "plain_subpix_rms_px": rms(plain_e), "corners": int(sum(len(e) for e in ours_e))}


def hard_aprilgrid(target, views: int = 6, seed: int = 21) -> dict:
    """Tags found per view under each of ``HARD_CONDITIONS``: ours, and OpenCV's ArUco alone."""
    tex = BoardTexture(target)
    params = cv2.aruco.DetectorParameters()
    params.markerBorderBits = target.tagBorderBits
    aruco = cv2.aruco.ArucoDetector(cv2.aruco.getPredefinedDictionary(APRILTAG_DICTIONARY), params)
    out = {}
    for cond in HARD_CONDITIONS:
        rng = np.random.default_rng(seed)
        ours, plain = [], []
        for _ in range(views):
            view, sensor = hard_view(RIG, tex.geometry, cond, rng)
            img, _ = render_board_view(RIG, view, tex, rng, sensor=sensor)
            ours.append(detect_corners(img, target).tags)
            _, ids, _ = aruco.detectMarkers(to_gray8(img))
            plain.append(0 if ids is None else int(np.sum(ids.ravel() < 36)))
        out[cond] = {"ours": ours, "aruco": plain}
    return out


def monte_carlo(target, sessions: int, tmp: Path, name: str) -> dict:
    """z = (estimate - truth) / reported sigma of ``MC_PARAMS`` over re-rendered clean sessions."""
    z = {k: [] for k in MC_PARAMS}
    for i in range(sessions):
        d = tmp / f"mc-{name}-{i}"
        write_session(d, RIG, target, "intrinsics", MC_VIEWS, np.random.default_rng(1000 + i), ss=MC_SUPERSAMPLING)
        res, _, _, _ = run_intrinsics([str(d)], target, model=None, f_init_px=13.16 / 4.46 * 1000)
        cov = res.solution.covariance
        est = dict(zip(cov.names, intrinsic_vector(res.solution.camera, cov.names)))
        true = dict(zip(cov.names, intrinsic_vector(TRUTH, cov.names)))
        for k in MC_PARAMS:
            if k in cov.names and cov.sigma(k) > 0:
                z[k].append((est[k] - true[k]) / cov.sigma(k))
        print(f"monte carlo {name} {i + 1}/{sessions}", file=sys.stderr)
    rms = {k: float(np.sqrt(np.mean(np.square(v)))) if v else None for k, v in z.items()}
    return {"sessions": sessions, "z_rms": rms, "n": {k: len(v) for k, v in z.items()},
            "interval": {k: honest_z_rms(len(v)) for k, v in z.items()}}


def honest_z_rms(n: int) -> tuple[float, float]:
    """95 % interval of the RMS of ``n`` standard normal draws."""
    if n < 2:
        return (float("nan"), float("nan"))
    return (float(np.sqrt(chi2.ppf(0.025, n) / n)), float(np.sqrt(chi2.ppf(0.975, n) / n)))


def errors(c: dict, std: dict | None = None) -> dict:
    out = {"fx_rel": c["fx"] / TRUTH.fx - 1, "fy_rel": c["fy"] / TRUTH.fy - 1,
           "cx_px": c["cx"] - TRUTH.cx, "cy_px": c["cy"] - TRUTH.cy}
    if std:
        out["z"] = {k: (c[k] - getattr(TRUTH, k)) / max(std[k], 1e-12) for k in ("fx", "fy", "cx", "cy")}
    return out


def ours(images: list[Path], target, keep: dict | None = None) -> tuple[dict, dict, list, float]:
    """``calib intrinsics``'s route; ``keep`` (a dict) receives the solution."""
    t0 = time.perf_counter()
    res, skipped, _, _ = run_intrinsics([str(p) for p in images], target, model=None, f_init_px=13.16 / 4.46 * 1000)
    dt = time.perf_counter() - t0
    c = res.solution.camera
    cam = {"fx": c.fx, "fy": c.fy, "cx": c.cx, "cy": c.cy, "rms_px": res.solution.rms_px, "model": res.solution.model}
    rejected = [Path(r["view"]).name for r in skipped + res.views_rejected]
    if keep is not None:
        keep["solution"] = res.solution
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
                                  "<=", 0.01, "%", "issue 19", ".3f"))
                out.append(Target(f"{lab} clean: worst cx, cy error", _pp(o), "<=", 0.5, "px", "issue 19", ".2f"))
            if kind == "clean":
                excess = max((abs(_px(o, k)) - abs(_px(p, k))) / o["std"][k] for k in ("fx", "fy", "cx", "cy"))
                out.append(Target(f"{lab} clean: ours' error beyond the plain script's, worst of fx fy cx cy, in ours' sigmas",
                                  excess, "<=", 1.0, "sigma", "issue 4", ".2f"))
            else:
                strict = name in CLEAN_JUDGED
                out.append(Target(f"{lab} hand-held: fx error", 100 * abs(o["fx_rel"]), "<=", 0.05 if strict else 0.1, "%",
                                  "issue 19" if strict else "issue 4", ".3f"))
                out.append(Target(f"{lab} hand-held: worst cx, cy error", _pp(o), "<=", 1.0 if strict else 2.0, "px",
                                  "issue 19" if strict else "issue 4", ".2f"))
                out.append(Target(f"{lab} hand-held: corrupt views not rejected (of {len(o['corrupt_views'])})",
                                  len(set(o["corrupt_views"]) - set(o["corrupt_rejected"])) if o["corrupt_views"] else None,
                                  "==", 0, "", "issue 4", "d"))
                out.append(Target(f"{lab} hand-held: fx error, ours below the plain script's",
                                  100 * abs(o["fx_rel"]), "<", 100 * abs(p["fx_rel"]), "%", "issue 4", ".3f"))
                out.append(Target(f"{lab} hand-held: worst cx, cy error, ours below the plain script's",
                                  _pp(o), "<", _pp(p), "px", "issue 4", ".2f"))
            out.append(Target(f"{lab} {kind}: wall time, ours / plain script", o["seconds"] / p["seconds"], "<=", 2.0, "x",
                              "issue 4", ".2f"))
    for name in report["corners"]:
        lab = LABELS[name]
        out.append(Target(f"{lab}: corner error on clean views, RMS", report["corners"][name]["ours_rms_px"], "<=", 0.02,
                          "px", "issue 19", ".4f"))
        m = (report["monte_carlo"] or {}).get(name) or {}
        for k in MC_PARAMS:
            n = (m.get("n") or {}).get(k, 0)
            out.append(Target(f"{lab}: {k} z RMS over {n} sessions (honest 95 %)", (m.get("z_rms") or {}).get(k),
                              "in", tuple(round(x, 2) for x in honest_z_rms(max(n, 30))), "", "issue 19", ".2f"))
    for cond, r in report["hard_aprilgrid"].items():
        out.append(Target(f"AprilGrid 6x6 {cond} views: fewest tags of 36 in a view ({len(r['ours'])} views)",
                          min(r["ours"]), ">=", 35, "", "issue 19", "d"))
    pc = report["pitch_commissioned"]
    out.append(Target("pitch error with the commissioned intrinsics (clean AprilGrid session)", abs(pc["pitch_error_deg"]),
                      "<=", 0.01, "deg", "issue 19", ".4f"))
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
    lines += ["", "| target | corner RMS, ours | plain cornerSubPix | corners | Monte Carlo z RMS (" + " ".join(MC_PARAMS) + ") |",
              "|---|---|---|---|---|"]
    for name in CLEAN_JUDGED:
        c = report["corners"][name]
        m = (report["monte_carlo"] or {}).get(name)
        zs = " ".join("-" if m is None or m["z_rms"][k] is None else f"{m['z_rms'][k]:.2f}" for k in MC_PARAMS)
        lines.append(f"| {LABELS[name]} | {c['ours_rms_px']:.4f} px | {c['plain_subpix_rms_px']:.4f} px | {c['corners']} "
                     f"| {zs}{'' if m is None else ' (%d sessions)' % m['sessions']} |")
    if not report["monte_carlo"]:
        lines.append("\nMonte Carlo: not run (`--monte-carlo 0`).")
    lines.append("\nAprilGrid 6x6, tags of 36 found per view (ours / ArUco alone): " + "; ".join(
        f"{cond} {' '.join(map(str, r['ours']))} / {' '.join(map(str, r['aruco']))}" for cond, r in report["hard_aprilgrid"].items()))
    pc = report["pitch_commissioned"]
    lines.append(f"Pitch from 8 plumb views with the intrinsics of the clean AprilGrid session: error {pc['pitch_error_deg']:+.4f} deg "
                 f"(sigma {pc['pitch_std_deg']:.4f}, cy's correlation with it {pc['rho_cy_pitch']:+.2f}), horizon row "
                 f"{pc['horizon_error_px']:+.2f} px.")
    p = report["pitch"]
    lines.append(f"Pitch from {p['views_used']} plumb views with the true intrinsics: error {p['pitch_error_deg']:+.4f} deg "
                 f"(sigma {p['pitch_std_deg']:.4f}), roll {p['roll_error_deg']:+.4f} deg, horizon row {p['horizon_error_px']:+.2f} px.")
    return "\n".join(lines)


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--monte-carlo", type=int, default=30, help="re-rendered sessions per judged target (default 30; "
                    "0 skips it)")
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
                kept = {}
                cam, std, rejected, dt = ours(imgs, t, kept)
                if name == "aprilgrid-6x6" and kind == "clean":
                    commissioned = kept["solution"]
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
        report["corners"] = {n: corner_accuracy(load_target(FLEET / f"{n}.yaml").model) for n in CLEAN_JUDGED}
        print("corners: done", file=sys.stderr)
        t = load_target(FLEET / "aprilgrid-6x6.yaml").model
        report["hard_aprilgrid"] = hard_aprilgrid(t)
        print("hard aprilgrid views: done", file=sys.stderr)
        report["monte_carlo"] = {n: monte_carlo(load_target(FLEET / f"{n}.yaml").model, mc, tmp, n)
                                 for n in CLEAN_JUDGED} if mc >= 2 else None
        # pitch from 8 plumb views with the true intrinsics
        d = tmp / "plumb"
        write_session(d, RIG, t, "plumb", 8, np.random.default_rng(5))
        views, _, _, _, _ = detect_views(gather_captures([str(d)]), t)
        p = measure_pitch(views, TRUTH, "plumb")
        true_horizon = TRUTH.cy - TRUTH.fy * np.tan(RIG.pitch_rad)
        report["pitch"] = {"pitch_error_deg": p.pitch_deg - RIG.pitch_deg, "roll_error_deg": p.roll_deg - RIG.roll_deg,
                           "pitch_std_deg": p.pitch_std_deg, "horizon_error_px": p.horizon_row_px - true_horizon,
                           "views_used": len(p.views_used)}
        # ... and with the intrinsics the clean AprilGrid session commissioned, their covariance carried
        pc = measure_pitch(views, commissioned.camera, "plumb", intrinsics_cov=commissioned.covariance)
        names = pc.covariance.names
        report["pitch_commissioned"] = {"pitch_error_deg": pc.pitch_deg - RIG.pitch_deg, "pitch_std_deg": pc.pitch_std_deg,
                                        "roll_error_deg": pc.roll_deg - RIG.roll_deg,
                                        "horizon_error_px": pc.horizon_row_px - true_horizon,
                                        "rho_cy_pitch": float(pc.covariance.correlation[names.index("cy"), names.index("pitch")])}
    text = results_markdown(report)
    targets = targets_of(report)
    stream = sys.stderr if args.json else sys.stdout
    print(text, file=stream)
    note = (f"24-view sessions of the default rig, seed 11; hand-held: 5 of the 24 views corrupt; wall times the median of "
            f"{args.timing_rounds} runs each; " + (f"Monte Carlo over {mc} sessions of {MC_VIEWS} views per judged target "
                                                  f"(rendered at {MC_SUPERSAMPLING} x {MC_SUPERSAMPLING})"
                                                  if mc >= 2 else "no Monte Carlo"))
    code = finish("bench_calib", text, targets, readme=not args.no_readme, out=stream, note=note)
    if args.json:
        print(json.dumps({**report, "targets": [t.as_dict() for t in targets], "exit_code": code}, default=float))
    return code


if __name__ == "__main__":
    sys.exit(main())
