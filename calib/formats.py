"""Intrinsics in the file formats users already have: OpenCV FileStorage, ROS camera_info, Kalibr camchain.

``export_camera(camera, fmt, path)`` writes one; ``import_camera(path)``
recognizes and reads any of the three. These are other tools' files, read as
those tools write them (not our strict config schema).
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import yaml

from calib.config.schema import Camera
from calib.errors import InputError

__all__ = ["EXPORT_FORMATS", "export_camera", "import_camera"]

EXPORT_FORMATS = ("opencv", "ros", "kalibr")


def _K(c: Camera) -> list[float]:
    return [c.fx, 0.0, c.cx, 0.0, c.fy, c.cy, 0.0, 0.0, 1.0]


def export_camera(c: Camera, fmt: str, path: Path, name: str = "camera") -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    w, h = c.image_size
    dist = list(c.dist) or [0.0] * 5
    if fmt == "opencv":
        fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
        fs.write("image_width", int(w))
        fs.write("image_height", int(h))
        fs.write("camera_matrix", np.array(_K(c)).reshape(3, 3))
        fs.write("distortion_coefficients", np.array(dist).reshape(1, -1))
        if c.rms_px is not None:
            fs.write("avg_reprojection_error", float(c.rms_px))
        fs.release()
        return
    if fmt == "ros":
        if len(dist) not in (5, 8):
            dist = (dist + [0.0] * 5)[:5]
        doc = {"image_width": int(w), "image_height": int(h), "camera_name": name,
               "camera_matrix": {"rows": 3, "cols": 3, "data": _K(c)},
               "distortion_model": "plumb_bob" if len(dist) == 5 else "rational_polynomial",
               "distortion_coefficients": {"rows": 1, "cols": len(dist), "data": dist},
               "rectification_matrix": {"rows": 3, "cols": 3, "data": [1.0, 0, 0, 0, 1.0, 0, 0, 0, 1.0]},
               "projection_matrix": {"rows": 3, "cols": 4, "data": [c.fx, 0.0, c.cx, 0.0, 0.0, c.fy, c.cy, 0.0, 0.0, 0.0, 1.0, 0.0]}}
        path.write_text(yaml.safe_dump(doc, sort_keys=False))
        return
    if fmt == "kalibr":
        if any(abs(x) > 0 for x in dist[4:]):
            raise InputError(f"{path}: Kalibr's radtan model has k1 k2 p1 p2 only, and this camera has k3 = {dist[4]:g}: "
                             "calibrate with --model k1k2p1p2 to export to Kalibr")
        doc = {"cam0": {"camera_model": "pinhole", "intrinsics": [c.fx, c.fy, c.cx, c.cy],
                        "distortion_model": "radtan", "distortion_coeffs": dist[:4], "resolution": [int(w), int(h)],
                        "rostopic": f"/{name}/image_raw"}}
        path.write_text(yaml.safe_dump(doc, sort_keys=False))
        return
    raise InputError(f"--export: must be one of {', '.join(EXPORT_FORMATS)}, got {fmt!r}")


def _camera(file: Path, w, h, K, dist) -> Camera:
    K = np.asarray(K, dtype=float).reshape(3, 3)
    try:
        return Camera(image_size=(int(w), int(h)), fx=float(K[0, 0]), fy=float(K[1, 1]), cx=float(K[0, 2]),
                      cy=float(K[1, 2]), dist=tuple(float(x) for x in np.asarray(dist, dtype=float).ravel()))
    except ValueError as exc:
        raise InputError(f"{file}: not a usable camera: {exc}") from None


def import_camera(path: Path) -> tuple[Camera, str]:
    """Read intrinsics from an OpenCV, ROS or Kalibr file, or our own camera file; returns (camera, format)."""
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise InputError(f"{path}: cannot read ({exc.strerror})") from None
    if text.lstrip().startswith("%YAML") or "!!opencv-matrix" in text:
        fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
        K = fs.getNode("camera_matrix").mat()
        d = fs.getNode("distortion_coefficients").mat()
        w, h = fs.getNode("image_width").real(), fs.getNode("image_height").real()
        fs.release()
        if K is None or d is None or not w:
            raise InputError(f"{path}: an OpenCV file needs camera_matrix, distortion_coefficients, image_width, image_height")
        return _camera(path, w, h, K, d), "opencv"
    try:
        doc = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise InputError(f"{path}: not YAML ({str(exc).splitlines()[0]})") from None
    if isinstance(doc, dict) and "fx" in doc and "image_size" in doc:  # our own camera file (calib intrinsics --out)
        from calib.config.errors import ConfigError, ConfigErrors
        from calib.config.fields import load_model
        from calib.config.strict_yaml import parse_yaml

        try:
            cam, _, _ = load_model(Camera, parse_yaml(text, str(path)), str(path))
        except (ConfigError, ConfigErrors) as exc:
            raise InputError(str(exc)) from None
        return cam, "camera"
    if isinstance(doc, dict) and "camera_matrix" in doc and "distortion_coefficients" in doc:
        try:
            return _camera(path, doc["image_width"], doc["image_height"], doc["camera_matrix"]["data"],
                           doc["distortion_coefficients"]["data"]), "ros"
        except (KeyError, TypeError) as exc:
            raise InputError(f"{path}: incomplete ROS camera_info: missing {exc}") from None
    if isinstance(doc, dict) and any(isinstance(v, dict) and "intrinsics" in v for v in doc.values()):
        cam = next(v for v in doc.values() if isinstance(v, dict) and "intrinsics" in v)
        if cam.get("camera_model", "pinhole") != "pinhole" or cam.get("distortion_model", "radtan") != "radtan":
            raise InputError(f"{path}: only Kalibr's pinhole-radtan cameras are supported, got "
                             f"{cam.get('camera_model')}-{cam.get('distortion_model')}")
        fu, fv, pu, pv = cam["intrinsics"]
        w, h = cam["resolution"]
        return _camera(path, w, h, [[fu, 0, pu], [0, fv, pv], [0, 0, 1]], list(cam.get("distortion_coeffs", [])) + [0.0]), "kalibr"
    raise InputError(f"{path}: not an OpenCV, ROS camera_info or Kalibr camchain file (nor a camera file of ours)")
