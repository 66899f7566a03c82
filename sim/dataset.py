"""Writing rendered turnout sequences: frames, masks, ``truth.jsonl``; video; YOLO datasets.

Layout of ``synth scene --out DIR``::

    DIR/frame_0000.png ...        (or .jpg; or DIR/scene.mp4 with --format mp4)
    DIR/masks/frame_0000.png      instance ids: 0 background, k + 1 the band of car k
    DIR/truth.jsonl               one object per frame (docs/synthetic-data.md)

``--format yolo`` writes an Ultralytics YOLO segmentation dataset instead:
``images/{train,val,test}/``, ``labels/{train,val,test}/`` (one line per band:
class 0 and its outline normalized to [0, 1], a band seen in pieces joined into one), and ``data.yaml``; frames are
split 6:2:2 as in the seed paper, shuffled with the seed.
"""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np

from sim.output import TruthWriter, write_image
from sim.presets import FRAME_RATE_HZ, preset_sequence
from sim.rig import Rig
from sim.scene import Scene, TrainGeometry
from sim.turnout import render_scene

__all__ = ["FORMATS", "write_scene", "write_frames", "write_sequence", "frame_truth", "join_pieces", "yolo_label_lines", "split_indices", "CLASS_NAME"]

FORMATS = ("png", "jpg", "mp4", "yolo")
CLASS_NAME = "window_band"


def frame_truth(rig: Rig, scene: Scene, preset: str, frame: int, file: str, instances: list, mask_file: str | None,
                time_s: float) -> dict:
    lighting = scene.lighting
    info = {"preset": preset, "has_train": scene.has_train, "n_cars": scene.n_cars if scene.has_train else 0,
            "lighting": lighting.__dict__, "occluders": len(scene.occluders),
            "clutter": {"panels": len(scene.panels),
                        "kinds": {k: sum(p.kind == k for p in scene.panels) for k in sorted({p.kind for p in scene.panels})},
                        "weather": scene.weather.__dict__ if scene.weather is not None else None}}
    if scene.has_train:
        info.update({"track": scene.track.__dict__, "front_m": scene.front_m, "window_height_m": scene.geometry.window_height_m})
        if scene.car_tracks:  # each car on its own line (a crossover's chords), its front at the line's point
            info["car_tracks"] = [t.__dict__ for t in scene.car_tracks]
    return {"file": file, "frame": frame, "time_s": time_s, "camera": rig.as_dict(), "scene": info,
            "mask": mask_file, "instances": instances}


def split_indices(n: int, rng: np.random.Generator) -> dict[str, list[int]]:
    """6:2:2 train/val/test split of n frames, shuffled."""
    order = rng.permutation(n)
    n_train = int(round(0.6 * n))
    n_val = int(round(0.2 * n))
    return {"train": sorted(order[:n_train].tolist()), "val": sorted(order[n_train:n_train + n_val].tolist()),
            "test": sorted(order[n_train + n_val:].tolist())}


def join_pieces(polygons: list) -> np.ndarray:
    """One outline (N, 2) for a band seen in pieces (a pillar in front of its car).

    The pieces, left to right, are joined where each comes nearest the next, by a bridge walked
    there and back (no area: the outline holds the pieces' pixels and no other's centre), as
    Ultralytics' converters merge a split object's segments into one label line.
    """
    pieces = sorted((np.asarray(p, np.float64).reshape(-1, 2) for p in polygons), key=lambda p: float(p[:, 0].min()))
    links = []
    for a, b in zip(pieces, pieces[1:]):
        d = ((a[:, None, :] - b[None, :, :]) ** 2).sum(-1)
        links.append(np.unravel_index(int(np.argmin(d)), d.shape))

    def walk(i: int, start: int) -> list:
        """Piece i all round from ``start`` back to it, the later pieces entered at its link."""
        p, out = pieces[i], []
        for k in range(len(p) + 1):
            j = (start + k) % len(p)
            out.append(p[j])
            if i < len(links) and k < len(p) and j == links[i][0]:
                out += walk(i + 1, int(links[i][1]))
                out.append(p[j])
        return out

    return np.array(walk(0, 0)[:-1])  # the outline closes itself: no repeat of its first point


def yolo_label_lines(instances: list, width: int, height: int) -> list[str]:
    """Ultralytics segmentation labels: ``0 x1 y1 x2 y2 ...`` normalized, one line per band (car): a band
    seen in pieces is one outline (``join_pieces``), as ``truth.jsonl`` counts it once."""
    lines = []
    for inst in instances:
        p = join_pieces(inst["polygons"])
        p = np.clip((p + 0.5) / [width, height], 0.0, 1.0)  # pixel centres -> edges of the image
        lines.append("0 " + " ".join(f"{x:.6f} {y:.6f}" for x, y in p))
    return lines


def write_scene(out_dir, rig: Rig, geometry: TrainGeometry, preset: str, n_frames: int, rng: np.random.Generator, *,
                fmt: str = "png", ss: int = 2, progress=None, setting: str | None = None) -> dict:
    """Render a preset sequence into ``out_dir`` (``setting``: the random preset's place); returns a summary."""
    if fmt not in FORMATS:
        raise ValueError(f"format: must be one of {', '.join(FORMATS)}, got {fmt!r}")
    seq = preset_sequence(preset, rig, geometry, n_frames, rng, setting)
    return write_frames(out_dir, rig, seq, preset, rng, fmt=fmt, ss=ss, progress=progress)


def write_sequence(out_dir, rig: Rig, seq, line_id: str, rng: np.random.Generator, *, fmt: str = "jpg", ss: int = 2,
                   progress=None) -> dict:
    """Render a line sequence (``sim.sequences.line_sequence``) into ``out_dir``: frames, masks and truth with
    each frame's time, trains and zones, and where the camera stands (``at``)."""
    pairs = [(scene, sensor) for scene, sensor, _, _ in seq.frames]
    extra = [{**truth, "line_id": line_id, "at": seq.at} for _, _, _, truth in seq.frames]
    name = seq.frames[0][3]["sequence"]
    summary = write_frames(out_dir, rig, pairs, f"line:{name}", rng, fmt=fmt, ss=ss, progress=progress,
                           times=[t for _, _, t, _ in seq.frames], extra=extra)
    summary.update({"at": seq.at, "target_track": seq.target_track, "line_id": line_id,
                    "added_occluders": [{"footprint": fp.round(4).tolist(), "top_m": top} for fp, top in seq.added_occluders]})
    if seq.odometry:  # a moving camera train: its odometry beside the frames (estimate run --odometry)
        (Path(out_dir) / "odometry.jsonl").write_text("".join(json.dumps({"time_s": t, "chainage_m": c}) + "\n"
                                                              for t, c in seq.odometry))
        summary["odometry"] = "odometry.jsonl"
    (Path(out_dir) / "sequence.json").write_text(json.dumps(summary, indent=1) + "\n")
    return summary


def write_frames(out_dir, rig: Rig, seq: list, preset: str, rng: np.random.Generator, *, fmt: str = "png", ss: int = 2,
                 progress=None, times: list | None = None, extra: list | None = None) -> dict:
    """Render ``(scene, sensor)`` pairs into ``out_dir`` as ``write_scene`` does (``preset``: their name in the truth).

    ``times``: each frame's time (default: ``FRAME_RATE_HZ`` apart); ``extra``: fields added to each frame's truth.
    """
    if fmt not in FORMATS:
        raise ValueError(f"format: must be one of {', '.join(FORMATS)}, got {fmt!r}")
    n_frames = len(seq)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    w, h = rig.camera.image_size_px
    splits = split_indices(n_frames, rng) if fmt == "yolo" else None
    split_of = {i: name for name, idx in (splits or {}).items() for i in idx}
    video = None
    if fmt == "mp4":
        video = cv2.VideoWriter(str(out / "scene.mp4"), cv2.VideoWriter_fourcc(*"mp4v"), FRAME_RATE_HZ, (w, h))
        if not video.isOpened():
            raise OSError(f"{out / 'scene.mp4'}: no MP4 encoder available in this OpenCV build")
    n_instances = 0
    with TruthWriter(out / "truth.jsonl") as tw:
        for i, (scene, sensor) in enumerate(seq):
            frame = render_scene(rig, scene, rng, ss=ss, sensor=sensor)
            stem = f"frame_{i:04d}"
            if fmt == "yolo":
                split = split_of[i]
                file = f"images/{split}/{stem}.jpg"
                write_image(out / file, frame.image, jpeg_quality=95)
                label = out / "labels" / split / f"{stem}.txt"
                label.parent.mkdir(parents=True, exist_ok=True)
                label.write_text("\n".join(yolo_label_lines(frame.instances, w, h)) + ("\n" if frame.instances else ""))
            elif fmt == "mp4":
                file = f"scene.mp4#{i}"
                video.write(frame.image)
            else:
                file = f"{stem}.{fmt}"
                write_image(out / file, frame.image, jpeg_quality=92)
            mask_file = f"masks/{stem}.png"
            write_image(out / mask_file, frame.mask)
            t = times[i] if times is not None else i / FRAME_RATE_HZ
            tw.write({**frame_truth(rig, scene, preset, i, file, frame.instances, mask_file, t),
                      **(extra[i] if extra is not None else {})})
            n_instances += len(frame.instances)
            if progress:
                progress(i + 1, n_frames)
    if video is not None:
        video.release()
    if fmt == "yolo":
        (out / "data.yaml").write_text(
            "# Ultralytics YOLO segmentation dataset written by `synth scene --format yolo`\n"
            f"path: {out.resolve()}\ntrain: images/train\nval: images/val\ntest: images/test\n"
            f"names:\n  0: {CLASS_NAME}\n")
    return {"out": str(out), "frames": n_frames, "instances": n_instances, "format": fmt,
            "splits": {k: len(v) for k, v in splits.items()} if splits else None}
