"""Every command that writes a config, SIGKILLed at random instants (issue 20): each file is then the old
version or the new one, whole, its history consistent; never torn.

Each command is run once to the end to time it, then ``KILLS_PER_COMMAND`` times (20 here; `make stress`
runs 200) killed at an instant drawn from the second half of that time (the start, Python's imports, is
most of a short command and writes nothing), and the files it may write are checked after each kill.
"""

from __future__ import annotations

import dataclasses
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from calib.config.fields import to_yaml
from calib.config.files import load_stock, load_target, load_train
from sim.calibration import write_session
from sim.rig import default_rig

KILLS = int(os.environ.get("KILLS_PER_COMMAND", "20"))
FLEET = "calib.fleet_cli"
CALIB = "calib.cli"
APRIL = "aprilgrid-6x6.yaml"


def _cmd(module: str, *args) -> list[str]:
    return [sys.executable, "-c", f"from {module} import main; main()", *map(str, args)]


def _timed(cmd: list[str]) -> float:
    t = time.perf_counter()
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert r.returncode in (0, 3), r.stderr  # 3: a check that ran and failed (check-pitch out of tolerance)
    return time.perf_counter() - t


def _kill_at_random(cmd: list[str], seconds: float, rng: np.random.Generator) -> bool:
    """Run ``cmd`` and SIGKILL it at a random instant of the second half of ``seconds``; whether it was killed
    (it may have ended first)."""
    p = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        p.wait(timeout=rng.uniform(0.5, 1.05) * seconds)
        return False
    except subprocess.TimeoutExpired:
        p.send_signal(signal.SIGKILL)
        p.wait()
        return True


def _same_but(a, b, fields: set[str]) -> bool:
    """Models ``a`` and ``b`` equal in every field but ``fields`` and the tools' own (last_write, history)."""
    skip = fields | {"last_write", "history"}
    return all(getattr(a, f.name) == getattr(b, f.name) for f in dataclasses.fields(a) if f.name not in skip)


def _check_train(path, old, changed: set[str]) -> str:
    """The train after a kill: whole, the old one or one that changed only ``changed``, and its history the
    old or one entry longer holding the replaced camera and mounting. Returns which."""
    new = load_train(path).model  # a torn file raises here
    if new == old:
        return "old"
    assert _same_but(new, old, changed), (path, changed)
    if (new.camera, new.mounting) != (old.camera, old.mounting):
        assert new.history[:-1] == old.history[:len(new.history) - 1]
        assert len(new.history) in (len(old.history), len(old.history) + 1)
        last = new.history[-1]
        assert (last.camera, last.mounting) == (old.camera, old.mounting)
    return "new"


@pytest.fixture(scope="module")
def sessions(tmp_path_factory):
    root = tmp_path_factory.mktemp("kill-sessions")
    from calib.config.files import load_target as lt
    from conftest import SHIPPED_FLEET

    t = lt(SHIPPED_FLEET / "targets" / APRIL).model
    write_session(root / "intrinsics", default_rig(), t, "intrinsics", 8, np.random.default_rng(5))
    write_session(root / "plumb", default_rig(), t, "plumb", 3, np.random.default_rng(6))
    return root


def _leftovers(d) -> list[str]:
    """Files a killed writer may leave beside the configs: its temp file (never read: not .yaml)."""
    return [p.name for p in d.iterdir() if p.name.endswith(".tmp")]


def test_killed_fleet_set_and_revert_leave_each_train_old_or_new(fleet_dir):
    rng = np.random.default_rng(20)
    path = fleet_dir / "trains" / "TWL-EXAMPLE-A.yaml"
    seen = {"old": 0, "new": 0}
    for k in range(KILLS):
        old = load_train(path).model
        cmd = _cmd(FLEET, "set", "TWL-EXAMPLE-A", f"description=kill {k}", "mounting.nominal_pitch_deg="
                   f"{7.5 + 0.01 * k:.2f}", "--fleet", fleet_dir)
        seconds = _timed(cmd) if k == 0 else seconds
        if k == 0:
            continue
        _kill_at_random(cmd, seconds, rng)
        seen[_check_train(path, old, {"description", "mounting"})] += 1
    assert seen["old"] + seen["new"] == KILLS - 1
    # revert swaps the camera and mounting with the history's newest entry: killed, either side of the swap
    assert _timed(_cmd(CALIB, "import", _camera_file(fleet_dir), "--train-config", path)) > 0  # a history to revert to
    for k in range(KILLS // 2):
        old = load_train(path).model
        cmd = _cmd(FLEET, "revert", "TWL-EXAMPLE-A", "--fleet", fleet_dir)
        _kill_at_random(cmd, seconds, rng)
        new = load_train(path).model
        assert new == old or ((new.camera, new.mounting) == (old.history[-1].camera, old.history[-1].mounting or new.mounting)
                              and len(new.history) == len(old.history)
                              and (new.history[-1].camera, new.history[-1].mounting) == (old.camera, old.mounting))


def _camera_file(fleet_dir):
    cam = load_train(fleet_dir / "trains" / "TWL-EXAMPLE-A.yaml").model.camera
    path = fleet_dir.parent / "camera.yaml"
    path.write_text(to_yaml(dataclasses.replace(cam, fx=cam.fx + 1.0)))
    return path


def test_killed_fleet_new_and_stock_add_leave_no_file_or_a_whole_one(fleet_dir):
    rng = np.random.default_rng(21)
    for kind, cmd, path, load in (
            ("train", _cmd(FLEET, "new", "TWL-KILL", "--stock", "mtr-m-train-twl", "--fleet", fleet_dir),
             fleet_dir / "trains" / "TWL-KILL.yaml", load_train),
            ("stock", _cmd(FLEET, "stock", "add", "kill-stock", "--name", "K", "--window-height-m", "0.8",
                           "--windows-per-car", "8", "--fleet", fleet_dir),
             fleet_dir / "rolling_stock" / "kill-stock.yaml", load_stock)):
        seconds = _timed(cmd)
        path.unlink()
        made = 0
        for _ in range(KILLS):
            _kill_at_random(cmd, seconds, rng)
            if path.exists():
                load(path)  # whole
                made += 1
                path.unlink()
        assert not _leftovers(path.parent) or all(x.startswith(f".{path.name}.") for x in _leftovers(path.parent))


@pytest.mark.parametrize("command", ["intrinsics", "import", "check-pitch"])
def test_killed_calib_writers_leave_the_train_old_or_new(fleet_dir, sessions, command):
    rng = np.random.default_rng(22)
    path = fleet_dir / "trains" / "TWL-EXAMPLE-A.yaml"
    target = fleet_dir / "targets" / APRIL
    cmd = {"intrinsics": _cmd(CALIB, "intrinsics", sessions / "intrinsics", "--target", target, "--train-config", path),
           "import": _cmd(CALIB, "import", _camera_file(fleet_dir), "--train-config", path),
           "check-pitch": _cmd(CALIB, "check-pitch", sessions / "plumb", "--target", target, "--train-config", path,
                               "--board", "plumb", "--write")}[command]
    changed = {"mounting"} if command == "check-pitch" else {"camera"}
    if command == "check-pitch":  # measured with the session's own intrinsics
        assert _timed(_cmd(CALIB, "intrinsics", sessions / "intrinsics", "--target", target, "--train-config", path)) > 0
    seconds = _timed(cmd)
    seen = {"old": 0, "new": 0}
    for _ in range(KILLS):
        old = load_train(path).model
        _kill_at_random(cmd, seconds, rng)
        seen[_check_train(path, old, changed)] += 1
    assert sum(seen.values()) == KILLS
    load_target(target)  # the target file is read, never written


def test_estimate_run_killed_mid_run_and_resumed_writes_what_an_unbroken_run_does(fleet_dir, tmp_path):
    """SIGKILLed part way (its last line maybe half written), then `--resume`: every frame once, in order, each
    record the unbroken run's (timings apart), tracks and zones included."""
    import json

    from estimator.records import without_timings
    from sim.dataset import write_scene
    from sim.scene import TrainGeometry

    train = fleet_dir / "trains" / "TWL-EXAMPLE-A.yaml"
    # the example train's camera is the default rig's nominal one, as the renderer's
    assert _timed(_cmd(FLEET, "set", "TWL-EXAMPLE-A", "camera.dist=[-0.08, 0.25, 0.0, 0.0, 0.0]", "--fleet", fleet_dir)) > 0
    new_id = load_train(train).model.camera.intrinsics_id
    assert _timed(_cmd(FLEET, "set", "TWL-EXAMPLE-A", f"mounting.intrinsics_id={new_id}", "--fleet", fleet_dir)) > 0
    scene = tmp_path / "scene"
    write_scene(scene, default_rig(8.0), TrainGeometry(window_height_m=0.793), "single-car", 12,
                np.random.default_rng(3), fmt="jpg")
    run = lambda out, *more: _cmd("estimator.cli", "run", scene, "--train-config", train, "--out", out, "--line",
                                  fleet_dir / "lines" / "turnout-example.yaml", "--at", "T1:0", "--fps", 4,
                                  "--workers", 1, *more)
    whole = tmp_path / "whole.jsonl"
    seconds = _timed(run(whole))
    rng = np.random.default_rng(23)
    killed = tmp_path / "killed.jsonl"
    for _ in range(3):
        _kill_at_random(run(killed), seconds, rng)
        r = subprocess.run(run(killed, "--resume"), capture_output=True, text=True, timeout=300)
        assert r.returncode == 0, r.stderr
        strip = lambda p: [without_timings(json.loads(x)) for x in p.read_text().splitlines()]
        assert strip(killed) == strip(whole)
        killed.unlink()
