"""An onnxruntime session for a segmenter's model, with its thread count.

In a worker process of ``estimate run --workers N`` a session runs on one
thread: the workers share the cores between them (two workers of two threads
each on two cores spend their time waiting for one another).
"""

from __future__ import annotations

import multiprocessing
from pathlib import Path

from calib.errors import InputError

__all__ = ["open_session", "session_threads"]


def session_threads(threads: int) -> int:
    """``threads`` in the main process, 1 in a worker process."""
    return 1 if multiprocessing.parent_process() is not None else threads


def open_session(path, threads: int):
    """``onnxruntime.InferenceSession`` on the CPU; an unloadable file is an ``InputError`` naming it."""
    import onnxruntime as ort  # only when a model is asked for

    opts = ort.SessionOptions()
    opts.intra_op_num_threads = session_threads(threads)
    opts.inter_op_num_threads = 1
    try:
        return ort.InferenceSession(str(Path(path)), opts, providers=["CPUExecutionProvider"])
    except Exception as exc:  # onnxruntime raises its own exception types
        raise InputError(f"{path}: not a loadable ONNX model ({exc.__class__.__name__})") from None
