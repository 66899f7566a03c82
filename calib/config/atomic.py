"""Atomic file writes (temp file in the same directory, fsync, rename) and the writers' lock of a config."""

from __future__ import annotations

import contextlib
import glob
import os
import re
import tempfile
from pathlib import Path

from filelock import FileLock, Timeout

from calib.config.errors import ConfigError

__all__ = ["LOCK_TIMEOUT_ENV", "LOCK_TIMEOUT_S", "atomic_write_text", "config_lock"]

#: How long a writer waits for another one's lock on the same config before it gives up (exit 1)
LOCK_TIMEOUT_S = 10.0
#: The environment variable that sets another wait, in seconds
LOCK_TIMEOUT_ENV = "FLEET_LOCK_TIMEOUT_S"


#: what ``tempfile.mkstemp`` puts between ``atomic_write_text``'s prefix and suffix
_TEMP_NAME = re.compile(r"[a-z0-9_]{8}\.tmp")


def atomic_write_text(path: str | os.PathLike, text: str) -> None:
    """Replace ``path`` with ``text`` so readers see the old file or the new, never a mix.

    The temp file lives in the target's directory (a rename across file
    systems is not atomic); it is fsynced before the rename and the directory
    after it, so a power cut leaves one whole version on disk.
    """
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        if path.exists():
            os.chmod(tmp, path.stat().st_mode & 0o7777)
        else:
            os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    dir_fd = os.open(path.parent, os.O_RDONLY)
    try:
        os.fsync(dir_fd)
    finally:
        os.close(dir_fd)


@contextlib.contextmanager
def config_lock(path: str | os.PathLike, holder: str, timeout_s: float | None = None):
    """Hold the writers' lock of config ``path`` for a whole read-modify-write.

    Every command that writes a config takes it, so two writers of one file
    at the same instant follow one another and neither's change is lost. The
    lock is ``.<name>.lock`` beside the file (an OS lock: a killed holder
    leaves it free); while held, ``.<name>.holder`` says who holds it
    (``holder``: the command line, with the process id). A writer that waits
    longer than ``timeout_s`` (default ``LOCK_TIMEOUT_S``, or the
    ``LOCK_TIMEOUT_ENV`` variable) gives up with a ``ConfigError`` naming the
    holder. Readers take no lock: a write's rename gives them the old file or
    the new. The temp files of writers killed before their rename are removed.
    """
    path = Path(path)
    if timeout_s is None:
        timeout_s = float(os.environ.get(LOCK_TIMEOUT_ENV, LOCK_TIMEOUT_S))
    lock = FileLock(path.parent / f".{path.name}.lock")
    who = path.parent / f".{path.name}.holder"
    try:
        lock.acquire(timeout=timeout_s)
    except Timeout:
        try:
            named = who.read_text(encoding="utf-8").strip() or "another writer"
        except OSError:
            named = "another writer"
        raise ConfigError(str(path), None, None, f"another writer holds it ({named}): waited {timeout_s:g} s; "
                          "try again when it is done") from None
    try:
        who.write_text(f"pid {os.getpid()}: {holder}\n", encoding="utf-8")
        for left in path.parent.glob(f".{glob.escape(path.name)}.*.tmp"):  # a killed writer's temp file (every
            if _TEMP_NAME.fullmatch(left.name[len(path.name) + 2:]):        # writer of the file holds this lock;
                with contextlib.suppress(OSError):                          # not another file's: T1.yaml.x's)
                    left.unlink()
        yield
    finally:
        with contextlib.suppress(OSError):
            who.unlink()
        lock.release()
