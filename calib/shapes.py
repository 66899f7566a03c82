"""Typed shape checks for the pure geometry functions.

A wrong array shape is a programming error that should say what was expected
and what arrived, not fail later inside a broadcast.
"""

from __future__ import annotations

import numpy as np

__all__ = ["ShapeError", "as_points"]


class ShapeError(ValueError):
    """An array argument has the wrong shape.

    Attributes
    ----------
    name : str
        The parameter's name.
    expected : str
        The expected shape, e.g. ``"(..., 2)"``.
    actual : tuple
        The shape that arrived.
    """

    def __init__(self, name: str, expected: str, actual: tuple) -> None:
        self.name = name
        self.expected = expected
        self.actual = tuple(actual)
        super().__init__(f"{name}: expected shape {expected}, got {self.actual}")


def as_points(a, last_dim: int, name: str) -> np.ndarray:
    """Return ``a`` as a float64 array whose last axis has length ``last_dim``.

    Parameters
    ----------
    a : array_like, (..., last_dim)
    last_dim : int
    name : str
        Parameter name used in the error.

    Raises
    ------
    ShapeError
        If ``a`` is a scalar or its last axis is not ``last_dim`` long.
    """
    arr = np.asarray(a, dtype=np.float64)
    if arr.ndim == 0 or arr.shape[-1] != last_dim:
        raise ShapeError(name, f"(..., {last_dim})", arr.shape)
    return arr
