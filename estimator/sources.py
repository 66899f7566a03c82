"""Frames to range: image files, directories, globs, videos, and live sources.

Files and videos are read by ``calib.captures.gather_captures`` (images as
8-bit BGR). A live source is a camera index (``0``) or a stream URL
(``rtsp://``, ``http://``...), read through OpenCV's VideoCapture; its frames
carry the wall time since the start. A frame that cannot be read is yielded
with ``image=None`` and the reason, never raised: one bad frame must not
stop a run.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from calib.captures import VIDEO_SUFFIXES, expand_inputs, gather_captures
from calib.errors import InputError

__all__ = ["Frame", "is_live", "iter_frames"]

LIVE_RETRIES = 3  # consecutive missing frames a live source may have before the run ends


@dataclass
class Frame:
    index: int  # position in the run, from 0
    source: str  # file, "video#frame" or "live-source#frame"
    time_s: float | None
    image: np.ndarray | None  # BGR uint8; None: unreadable
    problem: str | None = None
    live: bool = False
    path: str | None = None  # an image file not read yet (``defer_images``): whoever ranges it reads it

    def read(self) -> Frame:
        """This frame with its picture read (a deferred image file), or as it is."""
        if self.image is None and self.path is not None and self.problem is None:
            self.image = cv2.imread(self.path, cv2.IMREAD_COLOR)
            if self.image is None:
                self.problem = "not a readable image" if Path(self.path).exists() else "file not found"
        return self


def is_live(item: str) -> bool:
    """A camera index or a stream URL."""
    return item.isdigit() or "://" in item


def _live(item: str, start: int, max_frames: int | None):
    cap = cv2.VideoCapture(int(item) if item.isdigit() else item)
    if not cap.isOpened():
        raise InputError(f"{item}: cannot open the live source")
    t0 = time.perf_counter()
    i = misses = 0
    try:
        while max_frames is None or i < max_frames:
            ok, img = cap.read()
            if not ok:
                misses += 1
                if misses > LIVE_RETRIES:
                    return
                yield Frame(start + i, f"{item}#{i}", time.perf_counter() - t0, None, "no frame from the source", True)
            else:
                misses = 0
                yield Frame(start + i, f"{item}#{i}", time.perf_counter() - t0, img, live=True)
            i += 1
    finally:
        cap.release()


def _decoded(item: str, start: int, left: int | None):
    for k, c in enumerate(gather_captures([item], max_count=left, imread_flags=cv2.IMREAD_COLOR)):
        yield Frame(start + k, c.name, c.time_s, c.image, c.problem)


def _deferred(item: str, start: int, left: int | None):
    """Frames of image files, not read yet; a video's frames read here (they come in order from one decoder)."""
    k = 0
    for p in expand_inputs([item]):
        if left is not None and k >= left:
            return
        if p.suffix.lower() in VIDEO_SUFFIXES:
            for c in gather_captures([str(p)], max_count=None if left is None else left - k, imread_flags=cv2.IMREAD_COLOR):
                yield Frame(start + k, c.name, c.time_s, c.image, c.problem)
                k += 1
        else:
            yield Frame(start + k, str(p), None, None, path=str(p))
            k += 1


def iter_frames(inputs: list[str], max_frames: int | None = None, *, defer_images: bool = False):
    """Yield a ``Frame`` for every input frame, in order.

    ``defer_images``: image files are yielded unread (``Frame.read`` reads
    them), so that worker processes decode them side by side.
    """
    if not inputs:
        raise InputError("no input frames given")
    n = 0
    for item in inputs:
        left = None if max_frames is None else max_frames - n
        if left is not None and left <= 0:
            return
        if is_live(item):
            frames = _live(item, n, left)
        elif defer_images:
            if not expand_inputs([item]):  # as gather_captures says it
                raise InputError(f"no images found in {item}")
            frames = _deferred(item, n, left)
        else:
            frames = _decoded(item, n, left)
        for fr in frames:
            n += 1
            yield fr
