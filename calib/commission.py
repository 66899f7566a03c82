"""Commissioning steps as the commands run them: inputs in, a report and config values out.

Glue between captures on disk, the solvers (``calib.intrinsics``,
``calib.pitch``, ``calib.telephoto``) and the config schema; the CLIs only
parse and print.
"""

from __future__ import annotations

from pathlib import Path

import cv2

import calib
from calib.captures import detect_views, gather_captures
from calib.config.files import utc_now_iso
from calib.config.schema import Camera, Covariance
from calib.covariance import INTRINSIC_NAMES
from calib.errors import InputError
from calib.intrinsics import CalibrationResult, calibrate, coverage, solve, verdict

__all__ = ["run_intrinsics", "camera_config", "intrinsics_report", "seed_focal_px", "write_camera_file"]


def seed_focal_px(lens_mm: float | None, pixel_um: float | None) -> float | None:
    """Focal length in pixels from the lens and the pixel pitch (lens mm / pixel um x 1000)."""
    if lens_mm is None and pixel_um is None:
        return None
    if lens_mm is None or pixel_um is None:
        raise InputError("--lens-mm and --pixel-um go together: give both or neither")
    if not (0 < lens_mm < 2000 and 0 < pixel_um < 100):
        raise InputError(f"--lens-mm / --pixel-um: implausible values {lens_mm} mm, {pixel_um} um")
    return lens_mm / pixel_um * 1000.0


def run_intrinsics(inputs: list[str], target, *, model: str | None, f_init_px: float | None,
                   every: int = 1, max_count: int | None = None, min_corners: int = 8):
    """Read, detect, calibrate. Returns ``(result, skipped views, image size, views)``."""
    views, skipped, _, size, hint = detect_views(gather_captures(inputs, every, max_count), target, min_corners)
    if not views:
        reason = hint or "no view shows enough of the target: check the target file, focus and exposure"
        raise InputError(f"nothing to calibrate with: {reason}")
    tilt_max = None
    if len(views) >= 4:
        try:
            sol = solve(views, size, "k1k2", f_init_px, with_std=False)
            tilt_max = coverage(views, size, sol.rvecs)["tilt_deg_max"]
        except cv2.error:
            tilt_max = None
    if tilt_max is not None and tilt_max < 5.0:
        raise InputError(f"degenerate session: every board faces the camera (tilt at most {tilt_max:.1f} deg), so "
                         "focal length cannot be told from distance: tilt the board 20-40 deg in some views")
    try:
        result = calibrate(views, size, model=model, f_init_px=f_init_px)
    except ValueError as exc:
        raise InputError(f"{exc} ({len(skipped)} skipped: {', '.join(s['view'] + ': ' + s['reason'] for s in skipped[:3])})") from None
    return result, skipped, size, views


def camera_config(result: CalibrationResult, target_name: str) -> Camera:
    sol = result.solution
    cam = sol.camera
    return Camera(image_size=tuple(cam.image_size_px), fx=cam.fx, fy=cam.fy, cx=cam.cx, cy=cam.cy, dist=cam.dist,
                  rms_px=round(sol.rms_px, 5), views=len(result.views_used), target=target_name,
                  calibrated_at=utc_now_iso(), tool_version=f"turnout-ranging {calib.__version__}",
                  covariance=Covariance.of(sol.covariance))


def intrinsics_report(result: CalibrationResult, camera: Camera, skipped: list) -> dict:
    ok, advice = verdict(result)
    cov = camera.covariance
    return {
        "camera": {"image_size": list(camera.image_size), "fx": camera.fx, "fy": camera.fy, "cx": camera.cx,
                   "cy": camera.cy, "dist": list(camera.dist)},
        "std": {"fx": cov.sigma("fx"), "fy": cov.sigma("fy"), "cx": cov.sigma("cx"), "cy": cov.sigma("cy"),
                "dist": [cov.sigma(k) for k in INTRINSIC_NAMES[4:4 + len(camera.dist)]]},
        "covariance": cov.as_dict(),
        "intrinsics_id": camera.intrinsics_id,
        "model": result.solution.model,
        "model_scores_heldout_rms_px": result.model_scores,
        "rms_px": result.solution.rms_px,
        "views_used": result.views_used,
        "views_rejected": skipped + result.views_rejected,
        "corners_rejected": result.corners_rejected,
        "per_view_rms_px": dict(zip(result.views_used, result.solution.view_rms_px)),
        "coverage": result.coverage,
        "split_half": result.split_half,
        "trustworthy": ok,
        "advice": advice,
    }


def write_camera_file(path: Path, camera: Camera) -> None:
    """A standalone intrinsics file (the train file's ``camera`` block, with a header)."""
    from calib.config.atomic import atomic_write_text
    from calib.config.fields import to_yaml

    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(path, to_yaml(camera, header="Camera intrinsics written by `calib intrinsics` "
                                                    "(the `camera` block of a train file)."))

