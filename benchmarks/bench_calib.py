"""Calibration accuracy and speed on rendered sessions of the default rig, beside plain OpenCV.

For each target type, sessions of 24 views (boards 2.5-4.5 m away, tilted up to
35 deg): errors of fx, fy (relative) and of the principal point (px), each
against its reported standard deviation; a hand-held session with corrupt views
(bowed board, rolling shutter, motion blur, defocus); a Monte Carlo over
re-rendered sessions (reported sigma vs empirical spread); pitch and roll from
8 plumb-board views and the horizon row they imply. Beside it, in the same
process on the same images, a plain OpenCV script (find corners, cornerSubPix,
calibrateCamera with its default model) and both wall times.

    .venv/bin/python benchmarks/bench_calib.py [--monte-carlo N (default 20; 0 skips it)] [--json]
"""

from __future__ import annotations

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

FLEET = Path("fleet_configs/targets")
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


def main() -> None:
    mc = int(sys.argv[sys.argv.index("--monte-carlo") + 1]) if "--monte-carlo" in sys.argv else 20
    report = {"rig": RIG.as_dict(), "targets": {}, "statistic": "per session; Monte Carlo: spread over sessions"}
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        for name in ("checkerboard-9x6", "checkerboard-11x8", "charuco-10x7", "aprilgrid-6x6"):
            t = load_target(FLEET / f"{name}.yaml").model
            row = {}
            for kind, bad in (("clean", 0), ("hand-held", 5)):
                d = tmp / f"{name}-{kind}"
                recs = write_session(d, RIG, t, "intrinsics", 24, np.random.default_rng(11), bad_views=bad)
                imgs = sorted(d.glob("view_*.png"))
                cam, std, rejected, dt = ours(imgs, t)
                plain = plain_opencv(imgs, t)
                corrupt = [r["file"] for r in recs if r["defects"]]
                row[kind] = {"ours": {**errors(cam, std), "rms_px": cam["rms_px"], "model": cam["model"], "seconds": dt,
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
    if "--json" in sys.argv:
        print(json.dumps(report, default=float))
        return
    print(f"{'target':18s} {'session':10s} {'who':7s} {'fx %':>8s} {'fy %':>8s} {'cx px':>7s} {'cy px':>7s} {'rms':>6s} {'s':>6s}  rejected corrupt")
    for name, row in report["targets"].items():
        for kind, r in row.items():
            for who in ("ours", "plain_opencv"):
                e = r[who]
                rej = f"{len(e['corrupt_rejected'])}/{len(e['corrupt_views'])}" if who == "ours" else "-"
                print(f"{name:18s} {kind:10s} {who[:7]:7s} {100 * e['fx_rel']:8.4f} {100 * e['fy_rel']:8.4f} {e['cx_px']:7.2f} "
                      f"{e['cy_px']:7.2f} {e['rms_px']:6.3f} {e['seconds']:6.1f}  {rej}")
    m = report["monte_carlo"]
    if m:
        print(f"Monte Carlo over {m['sessions']} sessions: fx spread {m['fx_spread_px']:.2f} px vs reported {m['fx_sigma_reported_px']:.2f} "
              f"(ratio {m['fx_ratio']:.2f}); cy {m['cy_spread_px']:.2f} vs {m['cy_sigma_reported_px']:.2f} (ratio {m['cy_ratio']:.2f})")
    p = report["pitch"]
    print(f"pitch from {p['views_used']} plumb views: error {p['pitch_error_deg']:+.4f} deg (sigma {p['pitch_std_deg']:.4f}), "
          f"roll {p['roll_error_deg']:+.4f} deg, horizon row {p['horizon_error_px']:+.2f} px")


if __name__ == "__main__":
    main()
