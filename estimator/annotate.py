"""Annotated frames: band outlines, fitted edges, ranges, track ids, zone states (a picture to look at, not read)."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

__all__ = ["AnnotationWriter", "annotate_frame"]

_COLOURS = [(60, 200, 255), (255, 160, 60), (120, 255, 120), (200, 120, 255), (60, 255, 255)]


_UNRANGED = (160, 160, 160)
ZONE_COLOURS_BGR = {"occupied": (40, 40, 230), "clear": (60, 190, 60), "unknown": (0, 170, 240)}


def _zone_panel(out: np.ndarray, zones: list[dict]) -> None:
    """Each zone's state as a coloured tag in the frame's top-left corner (with the track behind it)."""
    for i, z in enumerate(zones):
        text = f"{z['zone']}: {z['state']}"
        track = z.get("track", z.get("lost_track"))
        if z["state"] == "occupied" and track is not None:
            text += f" (track {track}" + (f", {z['distance_m']:.0f} m" if z.get("distance_m") else "") + ")"
        (w, h), _ = cv2.getTextSize(text, cv2.FONT_HERSHEY_SIMPLEX, 0.5, 1)
        y = 8 + 22 * i
        cv2.rectangle(out, (6, y), (14 + w, y + h + 8), ZONE_COLOURS_BGR[z["state"]], -1)
        cv2.putText(out, text, (10, y + h + 3), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (255, 255, 255), 1, cv2.LINE_AA)


def annotate_frame(image_bgr: np.ndarray, detections: list[dict], warnings: list[str] = (),
                   unranged: list[dict] = (), tracks: list[dict] = (), zones: list[dict] = ()) -> np.ndarray:
    """A copy of the frame with each detection's band, edges and range drawn on it (unranged bands outlined),
    the id of the track each detection fed (``tracks``: the record's), and the zones' states."""
    out = image_bgr.copy()
    fed = {t["detection"]: t for t in tracks if t.get("detection") is not None}
    for d in unranged:
        polygon = np.asarray(d["polygon"])
        cv2.polylines(out, [np.rint(polygon).astype(np.int32).reshape(-1, 1, 2)], True, _UNRANGED, 1, cv2.LINE_AA)
        u, v = polygon.min(axis=0)
        org = (int(np.clip(u, 2, out.shape[1] - 200)), int(np.clip(v + 16, 16, out.shape[0] - 4)))
        cv2.putText(out, f"not ranged: {d['reason']}", org, cv2.FONT_HERSHEY_SIMPLEX, 0.45, _UNRANGED, 1, cv2.LINE_AA)
    overlay = out.copy()
    for k, d in enumerate(detections):
        col = _COLOURS[k % len(_COLOURS)]
        poly = np.rint(np.asarray(d["polygon"])).astype(np.int32).reshape(-1, 1, 2)
        cv2.fillPoly(overlay, [poly], col)
    cv2.addWeighted(overlay, 0.25, out, 0.75, 0, dst=out)
    for k, d in enumerate(detections):
        col = _COLOURS[k % len(_COLOURS)]
        s = d["samples"]
        if not s:
            continue
        for key in ("v_top", "v_bottom"):
            pts = np.array([[x["u"], x[key]] for x in s]) * 4
            cv2.polylines(out, [np.rint(pts).astype(np.int32).reshape(-1, 1, 2)], False, col, 1, cv2.LINE_AA, shift=2)
        u = np.median([x["u"] for x in s])
        v = min(x["v_top"] for x in s)
        sigma = d.get("range_sigma_m")
        text = f"{d['range_m']:.2f} m" + (f" +/- {sigma:.2f}" if sigma is not None else "")
        track = fed.get(d.get("id"))
        if track is not None:
            text = f"#{track['id']}{'' if track['confirmed'] else '?'} " + text
        org = (int(np.clip(u - 60, 2, out.shape[1] - 170)), int(np.clip(v - 8, 16, out.shape[0] - 4)))
        cv2.putText(out, text, org, cv2.FONT_HERSHEY_SIMPLEX, 0.55, (0, 0, 0), 3, cv2.LINE_AA)
        cv2.putText(out, text, org, cv2.FONT_HERSHEY_SIMPLEX, 0.55, col, 1, cv2.LINE_AA)
    for i, w in enumerate(list(warnings)[:3]):
        cv2.putText(out, w[:110], (6, out.shape[0] - 10 - 18 * i), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (80, 80, 255), 1, cv2.LINE_AA)
    _zone_panel(out, zones)
    return out


class AnnotationWriter:
    """Writes annotated frames into a directory (one picture per frame) or one MP4 file."""

    def __init__(self, target: str, fps: float = 25.0) -> None:
        self.target = target
        self.fps = fps
        self._video = None
        self._to_video = target.lower().endswith((".mp4", ".avi"))
        self.written = 0
        if not self._to_video:
            Path(target).mkdir(parents=True, exist_ok=True)

    def write(self, name: str, picture: np.ndarray) -> None:
        if self._to_video:
            if self._video is None:
                Path(self.target).parent.mkdir(parents=True, exist_ok=True)
                h, w = picture.shape[:2]
                self._video = cv2.VideoWriter(self.target, cv2.VideoWriter_fourcc(*"mp4v"), self.fps, (w, h))
            self._video.write(picture)
        else:
            stem = Path(name).stem if "#" not in name else Path(name).name.replace("#", "_")
            cv2.imwrite(str(Path(self.target) / f"{stem}.jpg"), picture, [cv2.IMWRITE_JPEG_QUALITY, 90])
        self.written += 1

    def close(self) -> None:
        if self._video is not None:
            self._video.release()
            self._video = None
