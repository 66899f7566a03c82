"""Re-processing a fleet's recordings as tasks on Ray: `estimate batch MANIFEST --out DIR`.

One task a recording (a train's video, or directory of frames, with the line and place it was
recorded at): each runs `estimate run` itself, in its worker's process, one ranging process a
task (``--workers 1``: Ray spreads the recordings over the cores), so each recording's results
are those of a serial `estimate run` in every field but the timing ones. A recording's results
go to ``DIR/<train>/<name>.jsonl``; when it finishes, its summary to ``<name>.summary.json``
(written atomically): a batch run again skips the recordings that have one, and takes up the
others with ``--resume`` (a task's worker killed mid-recording: Ray retries the task, which
goes on after the last whole record). Ray is started in this process by default (nothing to set
up), or joins a cluster with ``address`` (docs/batch.md).

The manifest (YAML) lists the recordings::

    fleet: fleet_configs          # optional: where the trains are (default: $FLEET_CONFIGS or ./fleet_configs)
    recordings:
      - train: TWL-EXAMPLE-A      # a train id of the fleet, or a train YAML's path
        inputs: [rec/a.mp4]       # what `estimate run` takes: videos, directories, globs
        name: a                   # optional: default the first input's name
        line: lines/turnout-example.yaml   # optional, with at (and fps for images)
        at: T1:0
        fps: 25

or, instead of a file, a directory tree by train: ``DIR/<train id>/<recording>`` (a video, or a
directory of frames), every recording without a line.
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import sys
from dataclasses import asdict, dataclass
from pathlib import Path

from calib.captures import IMAGE_SUFFIXES, VIDEO_SUFFIXES
from calib.config.atomic import atomic_write_text
from calib.errors import InputError

__all__ = ["Recording", "read_manifest", "run_batch", "train_table"]

#: Ray's retries of a recording's task whose worker died (killed, out of memory)
TASK_RETRIES = 3


@dataclass(frozen=True)
class Recording:
    train: str  # the train's YAML
    inputs: tuple[str, ...]
    name: str
    train_id: str
    line: str | None = None
    at: str | None = None
    fps: float | None = None

    def run_args(self, out: Path) -> list[str]:
        """`estimate run`'s arguments for this recording, its results to ``out``."""
        args = ["run", *self.inputs, "--train-config", self.train, "--out", str(out), "--workers", "1", "--resume",
                "--json"]
        if self.line is not None:
            args += ["--line", self.line, "--at", self.at]
        if self.fps is not None:
            args += ["--fps", str(self.fps)]
        return args


def _fleet_dir(option: str | None, base: Path):
    """The ``FleetDir`` a manifest names (relative to the manifest's folder ``base``), or the default one."""
    from calib.config.fleet import FleetDir, resolve_fleet_dir

    if option is not None:
        p = Path(option)
        return FleetDir((p if p.is_absolute() else base / p).resolve())
    return FleetDir(resolve_fleet_dir(None)[0].resolve())


def read_manifest(path: str | os.PathLike) -> list[Recording]:
    """The recordings of a manifest file or of a directory tree by train (see the module docstring); an
    ``InputError`` naming the file and the entry for anything that does not fit."""
    import yaml

    path = Path(path)
    if path.is_dir():
        return _tree(path)
    try:
        doc = yaml.safe_load(path.read_text())
    except OSError as exc:
        raise InputError(f"{path}: cannot read the manifest ({exc.strerror or exc})") from None
    except yaml.YAMLError as exc:
        raise InputError(f"{path}: not YAML ({str(exc).splitlines()[0]})") from None
    if not isinstance(doc, dict) or not isinstance(doc.get("recordings"), list) or not doc["recordings"]:
        raise InputError(f"{path}: recordings: expected a list of recordings")
    base = path.parent.resolve()  # every path the tasks get is absolute: a cluster's workers start elsewhere
    fleet = _fleet_dir(doc.get("fleet"), base)
    out, names = [], set()
    for k, r in enumerate(doc["recordings"]):
        where = f"{path}: recordings[{k}]"
        if not isinstance(r, dict) or "train" not in r or "inputs" not in r:
            raise InputError(f"{where}: expected train and inputs")
        inputs = r["inputs"] if isinstance(r["inputs"], list) else [r["inputs"]]
        inputs = tuple(os.path.abspath(base / str(i)) if "://" not in str(i) else str(i) for i in inputs)
        train = str(r["train"])
        train_path = Path(train) if train.endswith((".yaml", ".yml")) else fleet.train_path(train)
        if not train_path.is_absolute() and train.endswith((".yaml", ".yml")):
            train_path = base / train_path
        if not train_path.is_file():
            raise InputError(f"{where}: train: no train file {train_path}")
        if ("line" in r) != ("at" in r):
            raise InputError(f"{where}: line and at go together")
        name = str(r.get("name") or Path(inputs[0]).stem)
        train_id = train_path.stem
        if (train_id, name) in names:
            raise InputError(f"{where}: name: {name!r} is already a recording of {train_id} (give each its own name)")
        names.add((train_id, name))
        line = r.get("line")
        if line is not None and not Path(line).is_absolute():
            line = str(fleet.root / line) if (fleet.root / line).is_file() else str(base / line)
        fps = r.get("fps")
        if fps is not None and not (isinstance(fps, (int, float)) and fps > 0):
            raise InputError(f"{where}: fps: expected a positive number, got {fps!r}")
        out.append(Recording(str(train_path.resolve()), inputs, name, train_id,
                             None if line is None else str(Path(line).resolve()), r.get("at"), fps))
    return out


def _tree(root: Path) -> list[Recording]:
    fleet = _fleet_dir(None, root)
    out, names = [], {}
    for train_dir in sorted(p for p in root.iterdir() if p.is_dir()):
        train_path = fleet.train_path(train_dir.name)
        if not train_path.is_file():
            raise InputError(f"{train_dir}: no train {train_dir.name!r} in the fleet {fleet.root}")
        for rec in sorted(train_dir.iterdir()):
            if rec.is_dir() or rec.suffix.lower() in VIDEO_SUFFIXES + IMAGE_SUFFIXES:
                other = names.setdefault((train_dir.name, rec.stem), rec)
                if other != rec:
                    raise InputError(f"{rec}: its name {rec.stem!r} is {other.name}'s too: rename one (each "
                                     "recording's results are <train>/<name>.jsonl)")
                out.append(Recording(str(train_path.resolve()), (str(rec.absolute()),), rec.stem, train_dir.name))
    if not out:
        raise InputError(f"{root}: no recordings in it (expected <train id>/<recording> folders or videos)")
    return out


def _paths(out_dir: Path, rec: Recording) -> tuple[Path, Path]:
    d = out_dir / rec.train_id
    return d / f"{rec.name}.jsonl", d / f"{rec.name}.summary.json"


def range_recording(rec: dict, out_dir: str) -> dict:
    """One recording through `estimate run` in this process (a Ray task's body); its summary, also written
    beside its results when it finished (exit 0)."""
    from calib.cli_support import run_app
    from estimator.cli import app

    r = Recording(**{**rec, "inputs": tuple(rec["inputs"])})
    results, summary_path = _paths(Path(out_dir), r)
    results.parent.mkdir(parents=True, exist_ok=True)
    out, err = io.StringIO(), io.StringIO()
    crash = None
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = run_app(app, "estimate", r.run_args(results))
        except Exception as exc:  # a bug, not the recording's fault: said as this recording's failure, the batch goes on
            code, crash = 1, f"{type(exc).__name__}: {exc}"
    try:
        summary = json.loads(out.getvalue())
    except json.JSONDecodeError:
        summary = {"ok": False}
    summary.update(train_id=r.train_id, name=r.name, exit_code=code, results=str(results))
    if code != 0:
        summary["error"] = crash or _last_words(err.getvalue()) or f"exit {code}"
        return summary
    summary["warnings"] = _warnings(results)
    atomic_write_text(summary_path, json.dumps(summary, default=float))
    return summary


def _last_words(stderr: str) -> str | None:
    """What ``stderr`` said last: its last line, or the text of the last box typer framed a usage error in."""
    lines = stderr.rstrip().splitlines()
    if not lines:
        return None
    tops = [k for k, ln in enumerate(lines) if ln.lstrip().startswith("╭")]
    if not tops or not lines[-1].lstrip().startswith("╰"):
        return lines[-1].strip()
    inside = [ln.strip().strip("│").strip() for ln in lines[tops[-1] + 1:-1]]
    return " ".join(ln for ln in inside if ln) or None


def _warnings(results: Path) -> int:
    from estimator.evaluate import read_jsonl

    return sum(len(r.get("warnings", ())) for r in read_jsonl(results))


def run_batch(recordings: list[Recording], out_dir: str | os.PathLike, *, address: str | None = None,
              cpus: int | None = None, progress=None) -> list[dict]:
    """Every recording's summary, in the manifest's order: those finished before read back, the others ranged
    as Ray tasks (``address``: a cluster's; default Ray started here with ``cpus`` CPUs, all by default).
    ``progress(done, total, frames)`` after each recording."""
    import ray

    out_dir = Path(out_dir).resolve()
    summaries: dict[int, dict] = {}
    todo = []
    for k, rec in enumerate(recordings):
        _, done = _paths(out_dir, rec)
        if done.is_file():
            summaries[k] = {**json.loads(done.read_text()), "skipped": True}
        else:
            todo.append(k)
    frames = sum(s.get("frames", 0) for s in summaries.values())
    if progress:
        progress(len(summaries), len(recordings), frames)
    if todo:
        # Ray's driver prints what it hears of its workers (one died: retried) on stdout, which is the summary's
        with contextlib.redirect_stdout(sys.stderr):
            started = not ray.is_initialized()
            if started:
                kw = ({"address": address} if address else  # "local": a Ray of this process's own, not a cluster found
                      {"address": "local", "num_cpus": cpus or os.cpu_count(), "include_dashboard": False})
                ray.init(**kw, log_to_driver=False, configure_logging=False)
            try:
                task = ray.remote(max_retries=TASK_RETRIES, num_cpus=1)(range_recording)
                pending = {task.remote(asdict(recordings[k]), str(out_dir)): k for k in todo}
                while pending:
                    ready, _ = ray.wait(list(pending), num_returns=1)
                    for ref in ready:
                        k = pending.pop(ref)
                        try:
                            summaries[k] = ray.get(ref)
                        except ray.exceptions.RayError as exc:  # its worker died every try, or Ray failed it
                            summaries[k] = _failed(recordings[k], out_dir, exc)
                        frames += summaries[k].get("frames", 0)
                        if progress:
                            progress(len(summaries), len(recordings), frames)
            finally:
                if started:
                    ray.shutdown()
    return [summaries[k] for k in range(len(recordings))]


def _failed(rec: Recording, out_dir: Path, exc: Exception) -> dict:
    """The summary of a recording whose task Ray failed: its worker died at every try (``WorkerCrashedError``:
    ``max_retries`` spent), Ray's memory monitor killed it (``OutOfMemoryError``, retried on a count of Ray's
    own), or the task raised outside ``estimate run`` (``RayTaskError``: its results' folder not writable)."""
    import ray.exceptions

    lines = str(exc).strip().splitlines()
    why = type(exc).__name__
    if isinstance(exc, ray.exceptions.WorkerCrashedError):
        why += f" after {TASK_RETRIES} retries"
    # a task's error ends with the exception it raised (after its traceback); Ray's own say why first
    said = (lines[-1] if isinstance(exc, ray.exceptions.RayTaskError) else lines[0]) if lines else ""
    return {"ok": False, "train_id": rec.train_id, "name": rec.name, "exit_code": 1,
            "results": str(_paths(out_dir, rec)[0]), "error": f"{why}: {said}".rstrip(": ")}


def train_table(summaries: list[dict]) -> list[dict]:
    """One row a train: recordings (and how many failed), frames, detections, warnings, and the zones' decided
    frames by state."""
    rows: dict[str, dict] = {}
    for s in summaries:
        row = rows.setdefault(s["train_id"], {"train_id": s["train_id"], "recordings": 0, "failed": 0, "frames": 0,
                                              "detections": 0, "warnings": 0,
                                              "decisions": {"occupied": 0, "clear": 0, "unknown": 0}})
        row["recordings"] += 1
        if s.get("exit_code", 0) != 0:
            row["failed"] += 1
            continue
        for key in ("frames", "detections", "warnings"):
            row[key] += s.get(key) or 0
        for zone in (s.get("zone_frames") or {}).values():
            for state, n in zone.items():
                row["decisions"][state] += n
    return list(rows.values())


class Progress:
    """A progress bar on stderr (tqdm) for the whole batch: recordings done of all, frames ranged, and the
    time left at the recordings' pace so far."""

    def __init__(self) -> None:
        self.bar = None

    def __call__(self, done: int, total: int, frames: int) -> None:
        from tqdm import tqdm

        if self.bar is None:
            self.bar = tqdm(total=total, initial=done, desc="batch", unit="recording", file=sys.stderr,
                            dynamic_ncols=True)
        self.bar.set_postfix({"frames": frames}, refresh=False)
        self.bar.update(done - self.bar.n)
        if done == total:
            self.bar.close()
