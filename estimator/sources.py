"""Frames to range: image files, directories, globs, videos, and live sources.

Files and videos are read by ``calib.captures.gather_captures`` (images as
8-bit BGR). A live source is a camera index (``0``) or a stream URL
(``rtsp://``, ``http://``...), read through OpenCV's VideoCapture; its frames
carry the wall time since the start. A live source is read by a thread of its
own as fast as it delivers, and the newest frame is the one ranged: frames
that arrived while the last one was being ranged are stale and dropped (each
frame says how many were dropped before it), not queued behind it. A frame that cannot be read is yielded
with ``image=None`` and the reason, never raised: one bad frame must not
stop a run.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from calib.captures import VIDEO_SUFFIXES, expand_inputs, gather_captures
from calib.errors import InputError

__all__ = ["Frame", "LatestFrame", "frame_total", "is_live", "iter_frames"]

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
    dropped: int = 0  # live: stale frames of the source dropped since the frame before this one
    captured_at: float | None = None  # live: ``time.perf_counter()`` when it was read from the source (its age)
    heartbeat: bool = False  # live: no frame came for the heartbeat interval; this stands for the missing one
    moving: bool = False  # the camera train moves (odometry): ``line`` is where it was at this frame
    line: object | None = None  # the line seen from the camera's place then (``TrackSides``); None: not known
    unplaced: str | None = None  # moving, and its place not known: why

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


class LatestFrame:
    """Reads a capture (``read() -> (ok, image)``, ``release()``) in a thread, keeping only its newest frame.

    ``take()`` waits for a frame newer than the last one taken and returns ``(ok, image, seq, dropped, t)``:
    the source's frame number, how many frames came and went unranged since the last one taken, and the
    ``time.perf_counter()`` when it was read. ``ok`` False with ``image`` None: a failed read;
    ``ended`` once the source has failed ``LIVE_RETRIES`` times in a row (or its reading raised), and
    then ``take()`` returns ``(False, None, seq, 0, t)`` at once. The capture is released by the reading
    thread itself when it stops (never while a read is in progress).
    """

    def __init__(self, capture) -> None:
        self._cap = capture
        self._cond = threading.Condition()
        self._latest: tuple[bool, np.ndarray | None, int, float] | None = None
        self._taken = -1
        self._stop = False
        self._ended = False
        self.error: str | None = None  # why the reading stopped, when a read raised
        self.last_ok_t = time.perf_counter()  # when the reader last got a frame (a stall is a long wait for one)
        self._thread = threading.Thread(target=self._grab, daemon=True)
        self._thread.start()

    def _grab(self) -> None:
        seq = misses = 0
        try:
            while not self._stop and misses <= LIVE_RETRIES:
                ok, img = self._cap.read()
                misses = 0 if ok else misses + 1
                if ok:
                    self.last_ok_t = time.perf_counter()
                with self._cond:
                    self._latest = (bool(ok), img if ok else None, seq, time.perf_counter())
                    self._cond.notify_all()
                seq += 1
        except Exception as exc:  # a capture backend's failure ends the source, it must not hang the run
            self.error = f"{type(exc).__name__}: {exc}"
        finally:
            with self._cond:
                self._ended = True
                self._cond.notify_all()
            self._cap.release()

    def take(self, timeout_s: float | None = None) -> tuple[bool, np.ndarray | None, int, int, float] | None:
        """The next frame as the class docstring says; None when ``timeout_s`` passed without one."""
        with self._cond:
            if not self._cond.wait_for(lambda: self._ended or (self._latest is not None and self._latest[2] > self._taken),
                                       timeout_s):
                return None
            if self._latest is None or self._latest[2] <= self._taken:  # ended, nothing new
                return False, None, self._taken, 0, time.perf_counter()
            ok, img, seq, t = self._latest
            dropped = seq - self._taken - 1
            self._taken = seq
            return ok, img, seq, dropped, t

    @property
    def ended(self) -> bool:
        return self._ended

    def close(self, wait: bool = True) -> None:
        """Stop reading (``wait``: for up to 2 s, for the reader to release the capture)."""
        self._stop = True
        if wait:
            self.join()

    def join(self, timeout_s: float = 2.0) -> None:
        """Wait up to ``timeout_s`` for the reader to stop (and release the capture)."""
        self._thread.join(timeout=timeout_s)


class _Opening:
    """``reopen()`` in a thread of its own, once those ``before`` it (the lost source's reader, a
    ``LatestFrame`` closed, and an earlier opening given up) have let the source go, up to 2 s each:
    ``done()`` once it returned, and then ``capture`` (None when it did not open, or raised). An opening
    ``abandon()``-ed (its run ended, or it took too long) releases the capture it opens."""

    def __init__(self, reopen, before=()) -> None:
        self.capture = None
        self._abandoned = False
        self._lock = threading.Lock()
        self._thread = threading.Thread(target=self._open, args=(reopen, before), daemon=True)
        self._thread.start()

    def _open(self, reopen, before) -> None:
        for other in before:  # a camera device opens once its last reader, or opener, has let it go
            if other is not None:
                other.join()
        if self._abandoned:  # given up while it waited: no open at all
            return
        try:
            cap = reopen()
        except Exception:  # a backend's failure to open is a try that failed
            return
        with self._lock:
            if cap.isOpened() and not self._abandoned:
                self.capture = cap
                return
        cap.release()

    def done(self) -> bool:
        return not self._thread.is_alive()

    def join(self, timeout_s: float = 2.0) -> None:
        self._thread.join(timeout=timeout_s)

    def abandon(self) -> None:
        """Give it up: a capture it opens from now on is released (one it opened already is its caller's)."""
        with self._lock:
            self._abandoned = True


#: Waits before each try to reopen a live source that was lost (the last one repeats), and how many tries
RECONNECT_DELAYS_S = (0.5, 1.0, 2.0, 4.0, 8.0)
RECONNECT_TRIES = 10
#: A live source that delivers nothing for this long has stalled: it is reopened as if lost
STALL_S = 5.0
#: How often a live source that is away is looked at (the reopening's wait, its open, the heartbeats)
AWAY_POLL_S = 0.02
#: A reopening that has not returned after this long is a failed try (its capture released if it comes)
OPEN_TIMEOUT_S = 60.0


def _live(item: str, start: int, max_frames: int | None, capture=None, heartbeat_s: float | None = None,
          reopen=None, stall_s: float = STALL_S):
    """A live source's frames; with ``heartbeat_s``, a heartbeat frame (``heartbeat``, no picture) each time
    that long passes without a new one (heartbeats do not count towards ``max_frames``).

    A source that ends, fails or stalls (its reader waited ``stall_s`` for a frame) is reopened with
    ``reopen()`` (a camera index or URL: ``cv2.VideoCapture`` again) after ``RECONNECT_DELAYS_S``, up to
    ``RECONNECT_TRIES`` reopenings since the last frame it gave (one that opens and ends at once uses
    them up); each loss is a frame with its ``problem`` (skipped), heartbeats go on while it is away, its
    frames' numbers go on from the last one's, and the run ends when it does not come back. ``capture`` given without ``reopen``: the
    source ends the run when it ends (a test's, or one that cannot be reopened).
    """
    if capture is None:
        reopen = reopen or (lambda: cv2.VideoCapture(int(item) if item.isdigit() else item))
        capture = reopen()
        if not capture.isOpened():
            raise InputError(f"{item}: cannot open the live source")
    t0 = time.perf_counter()
    latest = LatestFrame(capture)
    i = misses = beats = tries = 0  # tries: reopenings since the last frame the source gave
    opening = None
    seq_base = 0  # a reopened source counts its frames from 0 again: its frames go on from the last one's

    def frame(seq, t, problem):
        return Frame(start + i + beats, f"{item}#{seq}", t - t0, None, problem, True)

    def heartbeat(t):
        return Frame(start + i + beats, f"{item}#heartbeat", t - t0, None, live=True, heartbeat=True)

    beat_t = t0  # the last heartbeat while the source is away

    def away(done):  # heartbeats while it is away, one each heartbeat_s, until done()
        nonlocal beat_t, beats
        while not done():
            time.sleep(AWAY_POLL_S)
            if heartbeat_s is not None and time.perf_counter() >= beat_t + heartbeat_s:
                beat_t = time.perf_counter()
                yield heartbeat(beat_t)
                beats += 1

    try:
        while max_frames is None or i < max_frames:
            wait = heartbeat_s if reopen is None else min(heartbeat_s or stall_s, stall_s)
            got = latest.take(wait)
            # stalled: the reader has waited that long for a frame (however long this frame's ranging took)
            stalled = reopen is not None and time.perf_counter() - latest.last_ok_t > stall_s
            if got is None and not stalled:
                if heartbeat_s is not None:
                    yield heartbeat(time.perf_counter())
                    beats += 1
                continue
            ok, img, seq, dropped, t = got if got is not None else (False, None, -1, 0, time.perf_counter())
            lost = stalled or (not ok and (latest.ended or misses >= LIVE_RETRIES))
            if lost:
                why = (f"no frame for {stall_s:g} s" if stalled else f"it failed: {latest.error}" if latest.error
                       else "it ended")
                if reopen is None:
                    if latest.error:
                        yield frame(seq + 1, t, f"the source failed: {latest.error}")
                    return
                yield frame(seq_base + seq + 1, t, f"the source was lost ({why}): reconnecting")
                i += 1
                seq_base += max(seq, 0) + 2
                latest.close(wait=False)  # its reader may be stuck in a read: it releases the capture when back
                lost_reader, latest = latest, None
                beat_t = time.perf_counter()
                last_opening = None  # the try before, given up and maybe still opening
                while tries < RECONNECT_TRIES and latest is None:
                    until = time.perf_counter() + RECONNECT_DELAYS_S[min(tries, len(RECONNECT_DELAYS_S) - 1)]
                    tries += 1
                    yield from away(lambda: time.perf_counter() >= until)
                    # a stream's open can take its timeout (30 s): heartbeats go on meanwhile
                    opening = _Opening(reopen, (lost_reader, last_opening))
                    given_up = time.perf_counter() + OPEN_TIMEOUT_S
                    yield from away(lambda: opening.done() or time.perf_counter() > given_up)
                    opening.abandon()  # (a capture it opened is taken below; one it opens later, released)
                    if opening.capture is not None:
                        latest = LatestFrame(opening.capture)
                    last_opening, opening = opening, None
                if latest is None:
                    yield frame("end", time.perf_counter(), f"the source did not come back ({RECONNECT_TRIES} tries)")
                    return
                misses = 0
                continue
            misses = 0 if ok else misses + 1
            tries = 0 if ok else tries
            if not ok:
                yield Frame(start + i + beats, f"{item}#{seq_base + seq}", t - t0, None, "no frame from the source",
                            True, dropped=dropped)
            else:
                yield Frame(start + i + beats, f"{item}#{seq_base + seq}", t - t0, img, live=True, dropped=dropped,
                            captured_at=t)
            i += 1
    finally:
        if latest is not None:
            latest.close()
        if opening is not None:  # the run ended while the source was being reopened
            opening.abandon()
            if opening.capture is not None:  # opened, not yet the source's
                opening.capture.release()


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


def iter_frames(inputs: list[str], max_frames: int | None = None, *, defer_images: bool = False,
                heartbeat_s: float | None = None):
    """Yield a ``Frame`` for every input frame, in order.

    ``defer_images``: image files are yielded unread (``Frame.read`` reads
    them), so that worker processes decode them side by side. ``heartbeat_s``:
    a live source yields a heartbeat frame whenever that long passes without a frame.
    """
    if not inputs:
        raise InputError("no input frames given")
    n = 0
    for item in inputs:
        left = None if max_frames is None else max_frames - n
        if left is not None and left <= 0:
            return
        if is_live(item):
            frames = _live(item, n, left, heartbeat_s=heartbeat_s)
        elif defer_images:
            if not expand_inputs([item]):  # as gather_captures says it
                raise InputError(f"no images found in {item}")
            frames = _deferred(item, n, left)
        else:
            frames = _decoded(item, n, left)
        for fr in frames:
            n += not fr.heartbeat
            yield fr


def frame_total(inputs: list[str], max_frames: int | None = None) -> int | None:
    """How many frames ``inputs`` hold (images, and videos' frame counts as their files say), at most
    ``max_frames``; None with a live source, or a video that does not say."""
    if any(is_live(i) for i in inputs):
        return None
    n = 0
    for p in expand_inputs(inputs):
        if p.suffix.lower() in VIDEO_SUFFIXES:
            cap = cv2.VideoCapture(str(p))
            count = int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) if cap.isOpened() else 0
            cap.release()
            if count <= 0:
                return None
            n += count
        else:
            n += 1
    return n if max_frames is None else min(n, max_frames)
