"""A ranging run: frames in, results.jsonl (and annotated pictures) out, a summary back.

The I/O loop behind ``estimate run`` (docs/estimator.md): one JSON object per
frame, progress on stderr, per-frame latency for live sources.
"""

from __future__ import annotations

import itertools
import json
import multiprocessing
import os
import sys
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import cv2
import numpy as np

from calib.captures import quiet_opencv_warnings
from calib.errors import InputError
from estimator.annotate import AnnotationWriter, annotate_frame
from estimator.evaluate import read_jsonl
from estimator.pipeline import Estimator
from estimator.records import VALIDATE_ENV, problems
from estimator.tracking import ANY_BODY, Tracker, observe_all, track_range
from estimator.trains import TrainGrouper
from estimator.zones import ZoneDecider

BODY_HALF_WIDTH_AS_BUILT_SIGMA_M = 0.02  # a stock's body_width_m known: its half, as built and worn, one sigma

__all__ = ["run_frames"]


class _Progress:
    """A progress bar on stderr (tqdm): frames ranged of those the inputs hold (``total``, when known: files
    and videos) with the pace and the time left; a live source's count, pace and latency."""

    def __init__(self, live: bool, total: int | None = None) -> None:
        from tqdm import tqdm

        self.live = live
        self.bar = tqdm(total=None if live else total, desc="ranging", unit="frame", file=sys.stderr,
                        mininterval=0.5, dynamic_ncols=True)

    def __call__(self, n: int, dets: int, latency_ms: float) -> None:
        post = {"detections": dets, **({"latency_ms": round(latency_ms)} if self.live else {})}
        self.bar.set_postfix(post, refresh=False)
        self.bar.update(n - self.bar.n)

    def close(self) -> None:
        self.bar.close()


_WORKER: Estimator | None = None


def _init_worker(est: Estimator) -> None:
    global _WORKER
    cv2.setNumThreads(1)  # the workers share the cores between them
    quiet_opencv_warnings()  # a spawned process starts with OpenCV's default log level
    _WORKER = est


def _process(est: Estimator, fr, budget_s: float | None = None):
    """``(frame, FrameResult, seconds, problem)`` of one frame (problem: why it was skipped).

    ``budget_s``: a live frame's time budget (segmentation and ranging); files have none.
    """
    if fr.heartbeat:  # no frame came: nothing to range
        return fr, None, 0.0, None
    t0 = time.perf_counter()
    deadline = t0 + budget_s if budget_s is not None and fr.live else None
    return _ranged(est, *_segmented(est, fr), deadline=deadline)


def _segmented(est: Estimator, fr):
    """``(frame, instances, seconds, problem)``: a frame read and segmented (the pipelined loop's first stage)."""
    fr.read()
    if fr.image is None:
        return fr, None, 0.0, fr.problem
    t0 = time.perf_counter()
    try:
        instances = est.segment(fr.image)
    except ValueError as exc:  # a frame that does not fit the calibration
        return fr, None, 0.0, str(exc)
    return fr, instances, time.perf_counter() - t0, None


def _pipelined(est: Estimator, frames, budget_s: float | None = None):
    """One process, two stages: while frame N is ranged, frame N + 1 is read and segmented in a thread.

    Decoding and the network (OpenCV, onnxruntime) let the interpreter go, so
    the second core works on the next frame while this one's geometry runs:
    the throughput is nearer the slower stage's than the sum's. Results are
    those of ``Estimator.process``, in order; the seconds are both stages'.
    A live frame is not held back for the next one to arrive: it is ranged at
    once (latency first).
    """
    with ThreadPoolExecutor(1) as pool:
        pending = None
        for fr in itertools.chain(frames, [None]):  # None: the end, the last frame's turn (frames stay lazy)
            ahead = pool.submit(_segmented, est, fr) if fr is not None and not fr.live else None
            if pending is not None:
                yield _ranged(est, *pending.result())
            pending = ahead
            if fr is not None and fr.live:
                yield _process(est, fr, budget_s)


def _ranged(est: Estimator, fr, instances, seconds: float, problem, deadline: float | None = None):
    if problem is not None:
        return fr, None, 0.0, problem
    t0 = time.perf_counter()
    result = est.range(fr.image, instances, deadline, fr.moving, fr.line, fr.index)
    return fr, result, seconds + time.perf_counter() - t0, None


def _work(fr):
    out = _process(_WORKER, fr)
    fr.image = None  # the results go back without the picture
    return out


def _processed(est: Estimator, frames, workers: int, budget_s: float | None = None):
    """The frames' results in order; with ``workers`` > 1, from that many processes, else pipelined in this one.

    Deferred image files (``iter_frames(defer_images=True)``) are read by
    the workers; other frames travel to them decoded.
    """
    if workers <= 1:
        yield from _pipelined(est, frames, budget_s)
        return
    ctx = multiprocessing.get_context("spawn")  # fork would copy OpenCV's threads
    window = threading.Semaphore(4 * workers)  # frames in flight: a long video is not read ahead into memory

    def fed():
        for fr in frames:
            window.acquire()
            yield fr

    with ctx.Pool(workers, initializer=_init_worker, initargs=(est,)) as pool:
        images = {}
        for fr_back, result, dt, problem in pool.imap(_work, _keeping_images(fed(), images), chunksize=1):
            window.release()
            fr_back.image = images.pop(fr_back.index, None)
            yield fr_back, result, dt, problem


def _keeping_images(frames, images: dict):
    """Pass frames on, keeping each one's picture here (for annotation) while a worker ranges it."""
    for fr in frames:
        images[fr.index] = fr.image
        yield fr


def _body(stock) -> tuple:
    """``observe_all``'s body of a detection's stock: its band length, and its body's half width with that
    width's sigma where known (else ``observe``'s defaults for any body)."""
    if stock is not None and stock.body_width_m is not None:
        return stock.band_length_m, stock.body_width_m / 2, BODY_HALF_WIDTH_AS_BUILT_SIGMA_M
    return (stock.band_length_m if stock is not None else None, *ANY_BODY)


def observations(dets: list[dict], sides, stocks: dict) -> list:
    """A frame's detections as tracking observations from where the camera was (``sides``), with their stocks'
    band lengths and body widths (``stocks``: by id); those beyond every track's ends left out."""
    found = observe_all(dets, sides, [_body(stocks.get(d["stock"])) for d in dets])
    return [o for o in found if o is not None]


def mark_observed(dets: list[dict], obs: list) -> None:
    """Each detection given its observation (``observation``: the car's centre on a line track as this frame
    alone places it, the evidence the tracks filter), or none where it gave none."""
    by_id = {o.det_id: o for o in obs}
    for d in dets:
        o = by_id.get(d.get("id"))
        if o is None:
            d.pop("observation", None)
        else:
            d["observation"] = {"line_track": o.track_id, "chainage_m": round(o.s_m, 3),
                                "chainage_sigma_m": round(o.s_sigma_m, 3),
                                "chainage_shared_sigma_m": round(o.s_shared_sigma_m, 3), "whole": bool(o.whole),
                                "anchored": bool(o.anchored)}


def _frame_time(fr, fps: float | None) -> float | None:
    """A frame's time: its own (a video's, a live source's), or its index over ``--fps``, or None."""
    return fr.time_s if fr.time_s is not None else (fr.index / fps if fps else None)


def _placed(frames, fps: float | None, placer):
    """The frames with where the camera was at each (``train_setup.CameraPlacer``: odometry), before they are
    ranged (the band checks read the line from there)."""
    for fr in frames:
        if not fr.heartbeat:
            time_s = _frame_time(fr, fps)
            fr.moving = True
            fr.line, fr.unplaced = placer.at(time_s)
        yield fr


def _track_state(track, sides) -> dict:
    """A track's record: its state, and its range from the camera with that range's sigma."""
    r, sigma = track_range(track, sides)
    return {**track.state(), "range_m": round(r, 3), "range_sigma_m": round(sigma, 3)}


def _heartbeat(fr, seq: int, zones: ZoneDecider | None, line_ref: dict | None, heartbeat_s: float | None) -> dict:
    """The record standing for a frame that did not come (a live source silent for ``heartbeat_s``)."""
    why = f"no frame from the source for {heartbeat_s:g} s" if heartbeat_s else "no frame from the source"
    record = {"frame": fr.index, "seq": seq, "source": fr.source, "time_s": round(fr.time_s, 4), "process_ms": 0.0,
              "heartbeat": True, "detections": [], "unranged": [], "rejected": [], "warnings": [why]}
    if line_ref is not None:
        record["line"] = line_ref
    if zones is not None:
        record["zones"] = zones.unknown(why)
    return record


def _say_zone_changes(decisions: list[dict], states: dict, time_s: float | None) -> None:
    """Each zone whose decision differs from ``states`` (updated) said on stderr (``zone_change``)."""
    for z in decisions:
        if states.get(z["zone"]) != z["state"]:
            sys.stderr.write(f"\n{zone_change(z, states.get(z['zone']), time_s)}\n")
        states[z["zone"]] = z["state"]


def _check(record: dict, source: str) -> None:
    """Stop the run at a record that departs from ``estimator.records`` (the test suite's check)."""
    bad = problems(record)
    if bad:
        raise AssertionError(f"{source}: the record departs from estimator.records: {'; '.join(bad[:5])}")


def zone_change(zone: dict, before: str | None, time_s: float | None) -> str:
    """One line saying a zone's decision changed (a live run's stderr)."""
    when = f"{time_s:.2f} s" if time_s is not None else "untimed"
    why = f" track {zone['track']}" if "track" in zone else ""
    if "distance_m" in zone:
        why += f", {zone['distance_m']:.1f} m off"
    if zone.get("reason"):
        why += f" ({zone['reason']})"
    return f"zone {zone['zone']}: {before or 'start'} -> {zone['state']} at {when}{why}"


class _Tally:
    """A run's counts over its frame records (heartbeats apart): frames, detections, unranged and rejected
    bands (by check), and each zone's frames by state."""

    def __init__(self) -> None:
        self.frames = self.detections = self.unranged = 0
        self.rejected: dict[str, int] = {}
        self.zone_frames: dict[str, dict[str, int]] = {}

    def add(self, record: dict) -> None:
        self.frames += 1
        self.detections += len(record["detections"])
        self.unranged += len(record["unranged"])
        for band in record["rejected"]:
            self.rejected[band["check"]] = self.rejected.get(band["check"], 0) + 1
        for z in record.get("zones", ()):
            counts = self.zone_frames.setdefault(z["zone"], {"occupied": 0, "clear": 0, "unknown": 0})
            counts[z["state"]] += 1


def _whole_records(out: Path) -> list[dict]:
    """The whole records of an earlier run's results ``out`` (none when there is no file). A last line cut
    short (the run was killed while writing it) is cut off the file, so that the run goes on after the
    last whole record; any other line that does not parse is an ``InputError``."""
    if not out.is_file():
        return []
    data = out.read_bytes()
    end = data.rfind(b"\n") + 1
    if end < len(data):
        with open(out, "r+b") as f:
            f.truncate(end)
    return read_jsonl(out)


def run_frames(est: Estimator, frames, out: Path, annotate: str | None = None, workers: int = 1,
               frame_budget_ms: float | None = None, fps: float | None = None, zones: ZoneDecider | None = None,
               line: dict | None = None, heartbeat_s: float | None = None, placer=None, resume: bool = False,
               total: int | None = None) -> dict:
    """Range every frame of ``frames`` (``estimator.sources.Frame``), write results (JSON lines) to ``out``.

    Unreadable frames, and frames that do not fit the calibration, are
    skipped and reported; live frames are flushed as they are written.
    ``workers`` > 1 ranges frames in that many processes (throughput on
    several cores; results stay in order). ``frame_budget_ms``: each live
    frame's time budget (``Estimator.range``'s deadline; files have none: a
    file run's results do not depend on the machine's load). With the line
    (the estimator's ``settings.line``) and frame times (a video's, a live
    source's, or, for images, ``fps``: frame n at n / fps s), each record
    gets the carriages' ``tracks`` (``estimator.tracking``), and with
    ``zones`` (the line's, ``train_setup.zone_decider_of``) each protected
    zone's decision (``estimator.zones``; ``unknown`` in a frame without a
    time). Every record has its ``seq`` (records written before it);
    live frames their ``age_s`` (capture to record, what the zones'
    freshness rule reads); with ``line`` (``{"line_id", "sha256"}``) each
    record names the line it was decided on. A live source's heartbeat
    frames (no frame came for ``heartbeat_s``, ``sources.iter_frames``)
    become heartbeat records: no detections, every zone ``unknown``
    (or held ``occupied`` by a track lost inside). Returns the run's summary
    (frames, detections, skipped, timings, and each zone's frames by state).
    ``resume``: ``out`` holds an earlier run's records over the same inputs
    (killed, or stopped): the run goes on from the frame after the last
    whole record, the tracks and zones brought to where they were by
    replaying the records' detections through them, so
    that every record is the one an unbroken run writes, timings apart;
    the summary counts the whole file. ``total``: the frames the inputs hold,
    when known (``sources.frame_total``), for the progress bar's time left.
    """
    out.parent.mkdir(parents=True, exist_ok=True)
    done = _whole_records(out) if resume else []
    if done:
        last = done[-1]["frame"]
        frames = (fr for fr in frames if fr.index > last)
    if placer is not None:
        frames = _placed(frames, fps, placer)
    unplaced = 0
    writer = AnnotationWriter(annotate) if annotate else None
    dropped = over_budget = 0
    tally = _Tally()
    skipped = []
    latencies = []
    live = False
    progress = None
    t_start = time.perf_counter()
    t_first = t_last = None
    sides = est.settings.line
    tracker = Tracker(joins=sides.joins) if sides is not None else None
    grouper = TrainGrouper()
    stocks = {c.stock_id: c for c in est.settings.stocks}
    track_ids: set[int] = set()
    untimed = 0
    zone_states: dict[str, str] = {}
    beats = 0
    check_records = bool(os.environ.get(VALIDATE_ENV))  # the test suite's: every record against its schema
    line_ref = {"line_id": line["line_id"], "sha256": line["sha256"]} if line is not None else None
    for rec in done:  # an earlier run's records: counted, and replayed through the tracks and zones
        if rec.get("heartbeat"):
            beats += 1
            continue
        tally.add(rec)
        time_s = rec.get("time_s")
        if tracker is not None and time_s is None:
            untimed += 1
        elif tracker is not None:
            place = placer.at(time_s)[0] if placer is not None else sides
            unplaced += placer is not None and place is None
            live_tracks = tracker.update(time_s, observations(rec["detections"], place, stocks) if place is not None else [])
            grouper.update(live_tracks)
            track_ids.update(t["id"] for t in rec.get("tracks", ()) if t["confirmed"])
            if zones is not None and place is not None:
                if placer is not None:
                    zones.move(place)
                zones.decide(time_s, live_tracks, rec.get("conditions"), rec.get("age_s"))
    resumed = tally.frames  # the frames ranged by the earlier run: not in this run's timings
    with open(out, "a" if resume else "w") as f:
        budget_s = None if frame_budget_ms is None else frame_budget_ms / 1e3
        for fr, result, dt, problem in _processed(est, frames, workers, budget_s):
            live = live or fr.live
            dropped += fr.dropped
            progress = progress or _Progress(live, total)
            if problem is not None:
                skipped.append({"frame": fr.index, "source": fr.source, "reason": problem})
                sys.stderr.write(f"\nskipped {fr.source}: {problem}\n")
                continue
            if fr.heartbeat:
                record = _heartbeat(fr, beats + tally.frames, zones, line_ref, heartbeat_s)
                beats += 1
                if zones is not None:
                    _say_zone_changes(record["zones"], zone_states, fr.time_s)
                if check_records:
                    _check(record, fr.source)
                f.write(json.dumps(record, allow_nan=False) + "\n")
                f.flush()
                continue
            latencies.append(dt)
            t_first = t_first or time.perf_counter()
            t_last = time.perf_counter()
            dets = result.detections
            time_s = _frame_time(fr, fps)
            extra = {"dropped_before": fr.dropped} if fr.dropped else {}
            place = sides  # the line seen from where the camera was: --at's, or the odometry's at this frame
            if fr.moving:
                place = fr.line
                if place is None:
                    unplaced += 1
                    result.warnings.append(fr.unplaced)
                else:
                    cam = place.camera
                    extra["camera"] = {"x_m": round(cam.x_m, 3), "y_m": round(cam.y_m, 3),
                                       "heading_deg": round(float(np.degrees(cam.heading_rad)), 4),
                                       "along_sigma_m": round(place.along_std_m, 3)}
            if tracker is not None:
                if time_s is None:
                    untimed += 1
                else:
                    # the tracks live on in the ground frame; a frame without the camera's place observes nothing
                    obs = observations(dets, place, stocks) if place is not None else []
                    mark_observed(dets, obs)
                    live_tracks = tracker.update(time_s, obs)
                    trains = grouper.update(live_tracks)
                    extra["tracks"] = [_track_state(t, place) if place is not None else t.state() for t in live_tracks]
                    extra["trains"] = [tr.state() for tr in trains]
                    track_ids.update(t["id"] for t in extra["tracks"] if t["confirmed"])
            age_s = time.perf_counter() - fr.captured_at if fr.captured_at is not None else None
            if age_s is not None:
                extra["age_s"] = round(age_s, 4)
            if line_ref is not None:
                extra["line"] = line_ref
            if zones is not None:
                if time_s is None or tracker is None:
                    extra["zones"] = zones.unknown("the frame has no time (give --fps for images)")
                elif place is None:
                    extra["zones"] = zones.unknown(fr.unplaced)
                else:
                    if fr.moving:
                        zones.move(place)
                    extra["zones"] = zones.decide(time_s, live_tracks, result.conditions, age_s)
                if live:
                    _say_zone_changes(extra["zones"], zone_states, time_s)
            record = result.record(frame=fr.index, seq=tally.frames + beats, source=fr.source, time_s=time_s,
                                   process_ms=round(dt * 1e3, 2), **extra)
            over_budget += result.budget is not None
            if check_records:
                _check(record, fr.source)
            f.write(json.dumps(record, allow_nan=False) + "\n")
            if live:
                f.flush()
            if writer is not None:
                writer.write(fr.source, annotate_frame(fr.read().image, dets, result.warnings, result.unranged,
                                                       extra.get("tracks", ()), extra.get("zones", ())))
            tally.add(record)
            progress(tally.frames + len(skipped), tally.detections, dt * 1e3)
    if writer is not None:
        writer.close()
    if progress is not None:
        progress.close()
    wall = time.perf_counter() - t_start
    lat = sorted(latencies)
    n = tally.frames
    ranged = n - resumed
    steady = (ranged - 1) / (t_last - t_first) if ranged > 2 and t_last > t_first else None
    timings = {"wall_s": round(wall, 3), "frames_per_s": round(ranged / wall, 2) if wall > 0 else None,
               # once running (after the first frame: the workers' start is not in it)
               "frames_per_s_running": round(steady, 2) if steady else None,
               "first_frame_s": round(t_first - t_start, 3) if t_first else None,
               "process_ms_median": round(1e3 * lat[len(lat) // 2], 2) if lat else None,
               "process_ms_max": round(1e3 * lat[-1], 2) if lat else None}
    if n == 0 and not beats:
        if not skipped:
            raise InputError("no frames were read from the inputs")
        said = "; ".join(f"{s['source']}: {s['reason']}" for s in skipped[:3])
        raise InputError(f"no frame could be ranged, {len(skipped)} skipped ({said}{'; ...' if len(skipped) > 3 else ''})")
    return {"frames": n, "resumed_frames": resumed, "detections": tally.detections, "unranged": tally.unranged,
            "rejected": sum(tally.rejected.values()), "rejected_by_check": dict(sorted(tally.rejected.items())), "skipped_frames": len(skipped), "skipped": skipped[:50],
            "dropped_stale_frames": dropped, "frames_over_budget": over_budget, "heartbeats": beats,
            "confirmed_tracks": len(track_ids) if tracker is not None else None, "untimed_frames": untimed,
            "unplaced_frames": unplaced if placer is not None else None,
            "zone_frames": tally.zone_frames if zones is not None else None,
            "live": live, "workers": workers, "timings": timings}
