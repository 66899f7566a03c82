"""`estimate batch`: a fleet's recordings as Ray tasks, each ranged as a serial `estimate run` ranges it."""

import json

import numpy as np
import pytest
import yaml

from conftest import run_cli
from estimator.cli import app
from estimator.evaluate import read_jsonl
from estimator.records import without_timings
from sim.dataset import write_scene
from sim.rig import default_rig
from sim.scene import TrainGeometry

pytest.importorskip("ray")


def estimate(*args):
    return run_cli(app, "estimate", [str(a) for a in args])


def _records(path):
    return [without_timings(r) for r in read_jsonl(path)]


@pytest.fixture
def fleet_batch(fleet, fleet_dir, tmp_path):
    """A calibrated train (the renderer's rig), two recordings of it, a manifest."""
    assert fleet("set", "TWL-EXAMPLE-A", "camera.dist=[-0.08, 0.25, 0.0, 0.0, 0.0]").exit_code == 0
    from calib.config.files import load_train

    new_id = load_train(fleet_dir / "trains" / "TWL-EXAMPLE-A.yaml").model.camera.intrinsics_id
    assert fleet("set", "TWL-EXAMPLE-A", f"mounting.intrinsics_id={new_id}").exit_code == 0
    rec = tmp_path / "recordings"
    for k, preset in enumerate(("single-car", "parallel")):
        write_scene(rec / preset, default_rig(8.0), TrainGeometry(window_height_m=0.793), preset, 5,
                    np.random.default_rng(k), fmt="jpg")
    manifest = tmp_path / "manifest.yaml"
    manifest.write_text(yaml.safe_dump({"fleet": str(fleet_dir), "recordings": [
        {"train": "TWL-EXAMPLE-A", "inputs": [str(rec / "single-car")], "line": "lines/turnout-example.yaml",
         "at": "T1:0", "fps": 4},
        {"train": "TWL-EXAMPLE-A", "inputs": [str(rec / "parallel")]},
    ]}))
    return manifest, rec, fleet_dir


def test_a_batch_writes_each_recordings_results_as_a_serial_run_and_skips_them_when_run_again(fleet_batch, tmp_path):
    manifest, rec, fleet_dir = fleet_batch
    out = tmp_path / "batch"
    r = estimate("batch", manifest, "--out", out, "--cpus", 2, "--json")
    assert r.exit_code == 0, r.stderr
    s = json.loads(r.stdout)
    assert [x["name"] for x in s["recordings"]] == ["single-car", "parallel"] and s["ok"]
    train = fleet_dir / "trains" / "TWL-EXAMPLE-A.yaml"
    serial = {"single-car": ["--line", fleet_dir / "lines" / "turnout-example.yaml", "--at", "T1:0", "--fps", 4],
              "parallel": []}
    for name, extra in serial.items():
        mine = tmp_path / f"serial-{name}.jsonl"
        assert estimate("run", rec / name, "--train-config", train, "--out", mine, *extra).exit_code == 0
        assert _records(out / "TWL-EXAMPLE-A" / f"{name}.jsonl") == _records(mine)  # timings apart
    row, = s["trains"]
    assert row["train_id"] == "TWL-EXAMPLE-A" and row["recordings"] == 2 and row["frames"] == 10
    assert row["detections"] == sum(x["detections"] for x in s["recordings"]) > 0
    assert sum(row["decisions"].values()) == sum(len(x.get("zones", ())) for x in
                                                 map(json.loads, (out / "TWL-EXAMPLE-A" / "single-car.jsonl")
                                                     .read_text().splitlines()))
    before = (out / "TWL-EXAMPLE-A" / "parallel.jsonl").read_bytes()
    again = json.loads(estimate("batch", manifest, "--out", out, "--json").stdout)
    assert all(x.get("skipped") for x in again["recordings"]) and again["trains"] == s["trains"]
    assert (out / "TWL-EXAMPLE-A" / "parallel.jsonl").read_bytes() == before


def test_a_recording_that_fails_is_reported_and_the_others_finish(fleet_batch, tmp_path):
    manifest, rec, fleet_dir = fleet_batch
    doc = yaml.safe_load(manifest.read_text())
    doc["recordings"].append({"train": "TWL-EXAMPLE-A", "inputs": [str(tmp_path / "missing.mp4")]})
    doc["recordings"].append({"train": "TWL-EXAMPLE-A", "inputs": ["rtsp://camera/1"], "name": "live"})
    manifest.write_text(yaml.safe_dump(doc))
    r = estimate("batch", manifest, "--out", tmp_path / "b", "--cpus", 2)
    assert r.exit_code == 1
    assert "failed: TWL-EXAMPLE-A/missing: " in r.stdout and "no frame could be ranged" in r.stdout
    # a usage error (estimate run's exit 2, typer's box around it) is said in its own words
    assert "failed: TWL-EXAMPLE-A/live: " in r.stdout and "a live source cannot be resumed" in r.stdout
    assert (tmp_path / "b" / "TWL-EXAMPLE-A" / "parallel.summary.json").is_file()


@pytest.mark.parametrize("entry, message", [
    ({"inputs": ["x"]}, "expected train and inputs"),
    ({"train": "NOPE", "inputs": ["x"]}, "train: no train file"),
    ({"train": "TWL-EXAMPLE-A", "inputs": ["x"], "line": "l.yaml"}, "line and at go together"),
    ({"train": "TWL-EXAMPLE-A", "inputs": ["x"], "fps": -1}, "fps: expected a positive number"),
])
def test_a_manifest_that_does_not_fit_is_refused_naming_the_entry(fleet_batch, tmp_path, entry, message):
    manifest, _, fleet_dir = fleet_batch
    manifest.write_text(yaml.safe_dump({"fleet": str(fleet_dir), "recordings": [entry]}))
    r = estimate("batch", manifest, "--out", tmp_path / "b")
    assert r.exit_code == 1 and f"{manifest}: recordings[0]: {message}" in r.stderr


def test_a_directory_tree_by_train_is_a_manifest(fleet_batch, tmp_path, monkeypatch):
    from estimator.batch import read_manifest

    _, rec, fleet_dir = fleet_batch
    tree = tmp_path / "tree" / "TWL-EXAMPLE-A"
    tree.mkdir(parents=True)
    (tree / "morning").symlink_to(rec / "parallel")
    monkeypatch.setenv("FLEET_CONFIGS", str(fleet_dir))
    got = read_manifest(tmp_path / "tree")
    assert [(r.train_id, r.name, r.inputs) for r in got] == [("TWL-EXAMPLE-A", "morning", (str(tree / "morning"),))]


def test_two_recordings_of_one_name_in_a_tree_are_refused(fleet_batch, tmp_path, monkeypatch):
    from calib.errors import InputError
    from estimator.batch import read_manifest

    _, rec, fleet_dir = fleet_batch
    tree = tmp_path / "tree" / "TWL-EXAMPLE-A"
    (tree / "cab").mkdir(parents=True)
    (tree / "cab.avi").write_bytes(b"")
    monkeypatch.setenv("FLEET_CONFIGS", str(fleet_dir))
    with pytest.raises(InputError, match="its name 'cab' is"):
        read_manifest(tmp_path / "tree")


def _task_pids(title: str, ancestor: int) -> list[int]:
    """The processes descended from ``ancestor`` whose command line Ray set to ``title`` (a worker running that
    task: ``ray::<function>``); not another run's (a benchmark's, another checkout's)."""
    from pathlib import Path

    parent, titled = {}, []
    for proc in Path("/proc").iterdir():
        if not proc.name.isdigit():
            continue
        try:
            stat = (proc / "stat").read_text()
            parent[int(proc.name)] = int(stat[stat.rindex(")") + 2:].split()[1])
            if (proc / "cmdline").read_bytes().startswith(title.encode()):
                titled.append(int(proc.name))
        except (OSError, ValueError):  # it ended meanwhile
            pass

    def descends(pid):
        while pid in parent and pid > 1:
            pid = parent[pid]
            if pid == ancestor:
                return True
        return False

    return [pid for pid in titled if descends(pid)]


def _long_recording(fleet_batch, tmp_path):
    """A manifest of one recording of 60 frames (the single-car scene's, again and again); its results' path."""
    import shutil

    _, rec, fleet_dir = fleet_batch
    long = tmp_path / "long"
    long.mkdir()
    frames = sorted((rec / "single-car").glob("frame_*.jpg"))
    for k in range(60):
        shutil.copy(frames[k % len(frames)], long / f"frame_{k:04d}.jpg")
    manifest = tmp_path / "long.yaml"
    manifest.write_text(yaml.safe_dump({"fleet": str(fleet_dir), "recordings": [
        {"train": "TWL-EXAMPLE-A", "inputs": [str(long)]}]}))
    return manifest, long, tmp_path / "batch" / "TWL-EXAMPLE-A" / "long.jsonl"


def _batch_killing_its_worker(manifest, out, kill_when, times: int):
    """`estimate batch MANIFEST --out OUT --cpus 1 --json` in a process of its own, its task's worker SIGKILLed
    (up to ``times`` times) each time ``kill_when()`` holds while it runs; (exit code, summary, kills)."""
    import os
    import signal
    import subprocess
    import sys
    import time

    batch = subprocess.Popen([sys.executable, "-c", "from estimator.cli import main; main()", "batch", str(manifest),
                              "--out", str(out), "--cpus", "1", "--json"], stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE, text=True)
    kills = []
    deadline = time.monotonic() + 240
    try:
        while len(kills) < times and batch.poll() is None and time.monotonic() < deadline:
            pids = _task_pids("ray::range_recording", batch.pid)
            if pids and kill_when():
                for pid in pids:
                    os.kill(pid, signal.SIGKILL)
                kills.append(pids)
                while any(p in _task_pids("ray::range_recording", batch.pid) for p in pids):  # gone before the
                    time.sleep(0.01)                                                            # next look
            time.sleep(0.02)
        stdout, stderr = batch.communicate(timeout=300)
    finally:
        if batch.poll() is None:  # a hung batch: it and its Ray go, the test fails
            batch.kill()
            batch.wait()
    assert stdout, stderr[-3000:]
    # the summary alone on stdout, Ray's word of the deaths on stderr (not each: the last may come after its end)
    assert not kills or "A worker died or was killed" in stderr, stderr[-3000:]
    return batch.returncode, json.loads(stdout), kills


@pytest.mark.skipif(not __import__("sys").platform.startswith("linux"), reason="finds Ray's workers in /proc")
def test_a_killed_workers_recording_is_retried_and_goes_on_from_its_last_whole_record(fleet_batch, tmp_path):
    """The worker ranging a recording SIGKILLed part way: Ray runs the task again, which resumes the recording's
    results; they are a serial run's, every frame once."""
    manifest, long, results = _long_recording(fleet_batch, tmp_path)
    ten = lambda: results.is_file() and results.read_bytes().count(b"\n") >= 10
    code, summary, kills = _batch_killing_its_worker(manifest, tmp_path / "batch", ten, 1)
    assert len(kills) == 1, "the task ended before its worker could be killed"
    assert code == 0 and summary["ok"]
    got, = summary["recordings"]
    assert got["frames"] == 60 and 10 <= got["resumed_frames"] < 60  # the retried task went on, not afresh
    serial = tmp_path / "serial.jsonl"
    assert estimate("run", long, "--train-config", fleet_batch[2] / "trains" / "TWL-EXAMPLE-A.yaml", "--out", serial,
                    "--workers", 1).exit_code == 0
    assert _records(results) == _records(serial)


@pytest.mark.skipif(not __import__("sys").platform.startswith("linux"), reason="finds Ray's workers in /proc")
def test_a_recording_whose_worker_dies_at_every_try_is_reported_failed(fleet_batch, tmp_path):
    from estimator.batch import TASK_RETRIES

    manifest, _, _ = _long_recording(fleet_batch, tmp_path)
    code, summary, kills = _batch_killing_its_worker(manifest, tmp_path / "batch", lambda: True, TASK_RETRIES + 1)
    assert len(kills) == TASK_RETRIES + 1 and code == 1 and not summary["ok"]
    got, = summary["recordings"]
    assert got["exit_code"] == 1 and f"after {TASK_RETRIES} retries" in got["error"]
    assert summary["trains"][0]["failed"] == 1


def test_a_task_ray_failed_is_said_as_it_failed(tmp_path):
    """Retries are said only of a worker's death (Ray retries those alone); another failure in its own words."""
    import ray.exceptions

    from estimator.batch import TASK_RETRIES, Recording, _failed

    rec = Recording("t.yaml", ("a.mp4",), "a", "T1")
    died = _failed(rec, tmp_path, ray.exceptions.WorkerCrashedError())
    assert died["error"].startswith(f"WorkerCrashedError after {TASK_RETRIES} retries: ") and died["exit_code"] == 1
    assert died["results"] == str(tmp_path / "T1" / "a.jsonl") and (died["train_id"], died["name"]) == ("T1", "a")
    cancelled = _failed(rec, tmp_path, ray.exceptions.TaskCancelledError())
    assert cancelled["error"].startswith("TaskCancelledError") and "retries" not in cancelled["error"]
    oom = _failed(rec, tmp_path, ray.exceptions.OutOfMemoryError(
        "Task was killed due to the node running low on memory.\nMemory on the node: 9 GB\nRefer to the docs"))
    assert oom["error"] == "OutOfMemoryError: Task was killed due to the node running low on memory."
    raised = _failed(rec, tmp_path, ray.exceptions.RayTaskError(
        "range_recording", "Traceback (most recent call last):\n  File \"x.py\", line 1\nPermissionError: denied",
        PermissionError("denied")))
    assert raised["error"] == "RayTaskError: PermissionError: denied"
