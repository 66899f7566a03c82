"""Frames to range: image files, directories, globs, videos, and live sources.

A live source is a camera index (``0``) or a stream URL (``rtsp://``,
``http://``...), read through OpenCV's VideoCapture; its frames carry the wall
time since the start. Video frames carry their time in the file. A frame
that cannot be read is yielded with ``image=None`` and the reason, never
raised: one bad frame must not stop a run.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from calib.captures import VIDEO_SUFFIXES, expand_inputs
from calib.errors import InputError

__all__ = ["Frame", "is_live", "iter_frames"]


@dataclass
class Frame:
    index: int  # position in the run, from 0
    source: str  # file, "video#frame" or "live-source#frame"
    time_s: float | None
    image: np.ndarray | None  # BGR uint8; None: unreadable
    problem: str | None = None
    live: bool = False


def is_live(item: str) -> bool:
    """A camera index or a stream URL."""
    return item.isdigit() or "://" in item


def _video(cap, name: str, start: int, live: bool, max_frames: int | None):
    fps = cap.get(cv2.CAP_PROP_FPS) or 0.0
    t0 = time.perf_counter()
    i = 0
    misses = 0
    while max_frames is None or i < max_frames:
        ok, img = cap.read()
        if not ok:
            if live and misses < 3:  # a stream hiccup: report and try again
                misses += 1
                yield Frame(start + i, f"{name}#{i}", time.perf_counter() - t0, None, "no frame from the source")
                i += 1
                continue
            return
        misses = 0
        t = time.perf_counter() - t0 if live else (i / fps if fps > 0 else None)
        yield Frame(start + i, f"{name}#{i}", t, img, live=live)
        i += 1


def iter_frames(inputs: list[str], max_frames: int | None = None):
    """Yield a ``Frame`` for every input frame, in order."""
    items: list[tuple[str, object]] = []
    files = []
    for item in inputs:
        if is_live(item):
            items.append(("live", item))
        else:
            files.append(item)
            items.append(("files", item))
    if not items:
        raise InputError("no input frames given")
    n = 0
    for kind, item in items:
        if kind == "live":
            cap = cv2.VideoCapture(int(item) if item.isdigit() else item)
            if not cap.isOpened():
                raise InputError(f"{item}: cannot open the live source")
            for fr in _video(cap, item, n, True, None if max_frames is None else max_frames - n):
                n += 1
                yield fr
            cap.release()
            continue
        paths = expand_inputs([item])
        if not paths:
            raise InputError(f"{item}: no images or videos found")
        for p in paths:
            if max_frames is not None and n >= max_frames:
                return
            if p.suffix.lower() in VIDEO_SUFFIXES:
                cap = cv2.VideoCapture(str(p))
                if not cap.isOpened():
                    yield Frame(n, str(p), None, None, "cannot open video")
                    n += 1
                    continue
                for fr in _video(cap, str(p), n, False, None if max_frames is None else max_frames - n):
                    n += 1
                    yield fr
                cap.release()
                continue
            img = cv2.imread(str(p), cv2.IMREAD_COLOR) if Path(p).exists() else None
            problem = None if img is not None else ("file not found" if not Path(p).exists() else "not a readable image")
            yield Frame(n, str(p), None, img, problem)
            n += 1
