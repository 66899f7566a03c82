"""Writers of one config at the same instant: each waits for the other's lock, nothing is lost (issue 20)."""

import dataclasses
import os
import subprocess
import sys
import threading

import pytest

from calib.config.atomic import LOCK_TIMEOUT_ENV, config_lock
from calib.config.files import load_train
from conftest import snapshot

FLEET = [sys.executable, "-c", "from calib.fleet_cli import main; main()"]
PAIRS = int(os.environ.get("FLEET_LOCK_PAIRS", "6"))  # `make stress` runs 100


def _start(fleet_dir, *args, env=None):
    return subprocess.Popen([*FLEET, *args, "--fleet", str(fleet_dir)], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, env=env)


def test_two_fleet_sets_of_one_train_at_once_both_land(fleet_dir):
    """Each pair starts two `fleet set` of the same train at the same instant, each changing another field:
    both changes are in the file after both exit 0 (without the lock, one was lost 20 times in 20)."""
    path = fleet_dir / "trains" / "TWL-EXAMPLE-A.yaml"
    for k in range(PAIRS):
        a = _start(fleet_dir, "set", "TWL-EXAMPLE-A", f"description=pair {k}")
        b = _start(fleet_dir, "set", "TWL-EXAMPLE-A", f"mounting.height_above_rail_m={3.0 + 0.01 * k:.2f}")
        for p in (a, b):
            p.wait(timeout=120)
            assert p.returncode == 0, p.stderr.read()
        t = load_train(path).model
        assert t.description == f"pair {k}" and t.mounting.height_above_rail_m == pytest.approx(3.0 + 0.01 * k)


def test_a_writer_that_waits_too_long_exits_1_naming_the_holder_and_changes_nothing(fleet_dir):
    path = fleet_dir / "trains" / "TWL-EXAMPLE-A.yaml"
    before = snapshot(fleet_dir)
    with config_lock(path, "calib intrinsics ... (a test holding it)"):
        r = subprocess.run([*FLEET, "set", "TWL-EXAMPLE-A", "description=late", "--fleet", str(fleet_dir)],
                           capture_output=True, text=True, timeout=120, env={**os.environ, LOCK_TIMEOUT_ENV: "0.5"})
    assert r.returncode == 1
    line = r.stderr.strip().splitlines()[-1]
    assert str(path) in line and "a test holding it" in line and f"pid {os.getpid()}" in line and "0.5 s" in line
    assert "Traceback" not in r.stderr and snapshot(fleet_dir) == before


def test_a_writer_waits_for_the_holder_then_writes_on_the_file_as_the_holder_left_it(fleet_dir):
    """The second writer's read-modify-write starts after the first one's rename: it reads the new file."""
    from calib.config.fleet import save_train, update_train

    path = fleet_dir / "trains" / "TWL-EXAMPLE-A.yaml"
    done = threading.Event()
    with config_lock(path, "first"):
        t = load_train(path).model  # the holder's read: without the lock, the other's write would land after it
        p = _start(fleet_dir, "set", "TWL-EXAMPLE-A", "description=second")
        threading.Timer(2.0, done.set).start()
        done.wait()
        assert p.poll() is None  # still waiting for the lock
        save_train(path, dataclasses.replace(t, mounting=dataclasses.replace(t.mounting, height_above_rail_m=3.21)),
                   "first")
    p.wait(timeout=120)
    assert p.returncode == 0, p.stderr.read()
    t = load_train(path).model
    assert t.description == "second" and t.mounting.height_above_rail_m == pytest.approx(3.21)
    # and a change that raises writes nothing
    before = snapshot(fleet_dir)

    def refuse(loaded):
        raise ValueError("no")

    with pytest.raises(ValueError):
        update_train(path, refuse, "test")
    assert snapshot(fleet_dir) == before


def test_two_creators_of_one_train_at_once_one_wins_the_other_is_told(fleet_dir):
    procs = [_start(fleet_dir, "new", "TWL-NEW", "--stock", "mtr-m-train-twl") for _ in range(2)]
    codes = sorted(p.wait(timeout=120) for p in procs)
    assert codes == [0, 1]
    err = [p.stderr.read() for p in procs if p.returncode == 1][0]
    assert "already exists" in err and load_train(fleet_dir / "trains" / "TWL-NEW.yaml").model.train_id == "TWL-NEW"


def test_a_reader_during_writes_always_reads_a_whole_file(fleet_dir):
    """A process writes one train 300 times (each write a new description) while this one reads it as fast as
    it can: every read is a whole train, the one before some write or after it (never a torn or empty file)."""
    import time

    path = fleet_dir / "trains" / "TWL-EXAMPLE-A.yaml"
    first = load_train(path).model.description
    writer = subprocess.Popen([sys.executable, "-c", (
        "import dataclasses, sys\n"
        "from pathlib import Path\n"
        "from calib.config.fleet import update_train\n"
        "p = Path(sys.argv[1])\n"
        "for k in range(300):\n"
        "    update_train(p, lambda l, k=k: dataclasses.replace(l.model, description=f'write {k}'), 'test')\n"),
        str(path)], stderr=subprocess.PIPE, text=True)
    seen, reads = set(), 0
    deadline = time.monotonic() + 300
    try:
        while writer.poll() is None and time.monotonic() < deadline:
            seen.add(load_train(path).model.description)  # a torn file raises here (not YAML, a field missing)
            reads += 1
            time.sleep(0.001)
    finally:
        if writer.poll() is None:
            writer.kill()
            writer.wait()
    assert writer.returncode == 0, writer.stderr.read()
    assert reads > 50 and len(seen) > 10  # reads met the writes
    assert seen <= {first} | {f"write {k}" for k in range(300)}
    assert load_train(path).model.description == "write 299"


def test_the_next_writer_removes_a_killed_writers_temp_file(fleet_dir):
    """A writer SIGKILLed before its rename leaves its temp file beside the config; the next writer of that file
    (holding the lock no other writer of it can hold) removes it, and no other file's."""
    trains = fleet_dir / "trains"
    left = trains / ".TWL-EXAMPLE-A.yaml.k1ll3d_x.tmp"
    other = trains / ".TWL-EXAMPLE-B.yaml.k1ll3d_x.tmp"
    dotted = trains / ".TWL-EXAMPLE-A.yaml.x.yaml.k1ll3d_x.tmp"  # a train "TWL-EXAMPLE-A.yaml.x"'s, in its write
    for p in (left, other, dotted):
        p.write_text("camera: {fx")
    p = _start(fleet_dir, "set", "TWL-EXAMPLE-A", "description=after a kill")
    p.wait(timeout=120)
    assert p.returncode == 0, p.stderr.read()
    assert not left.exists() and other.exists() and dotted.exists()
    assert not (trains / ".TWL-EXAMPLE-A.yaml.holder").exists()
