"""An onnxruntime session for a segmenter's model, with its thread count.

In a worker process of ``estimate run --workers N`` a session runs on
``WORKER_THREADS`` (one) thread: the workers share the cores between them
(two workers of two threads each on two cores spend their time waiting for
one another: 21 frames/s against 37 on the parallel scene). Segmenters travel
to workers pickled, so they are pickled with that thread count.
"""

from __future__ import annotations

from pathlib import Path

from calib.errors import InputError

__all__ = ["WORKER_THREADS", "open_session"]

WORKER_THREADS = 1


def open_session(path, threads: int):
    """``onnxruntime.InferenceSession`` on the CPU; an unloadable file is an ``InputError`` naming it."""
    import onnxruntime as ort  # only when a model is asked for

    opts = ort.SessionOptions()
    opts.intra_op_num_threads = threads
    opts.inter_op_num_threads = 1
    try:
        return ort.InferenceSession(str(Path(path)), opts, providers=["CPUExecutionProvider"])
    except Exception as exc:  # onnxruntime raises its own exception types
        raise InputError(f"{path}: not a loadable ONNX model ({exc.__class__.__name__})") from None
