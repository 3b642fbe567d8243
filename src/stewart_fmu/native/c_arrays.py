"""numpy arrays handed to the native NMPC's C through ctypes, without copies where the layout fits."""

from __future__ import annotations

import ctypes

import numpy as np

DOUBLES = ctypes.POINTER(ctypes.c_double)
"""``double *``."""


def pointer(array: np.ndarray | None) -> DOUBLES:
    """A pointer to a C-ordered float64 array's data (NULL for None); the caller keeps the array alive.

    Raises
    ------
    ValueError
        The array is of another type or layout (the C would read it wrong).

    """
    if array is None:
        return DOUBLES()
    if array.dtype != np.float64 or not array.flags.c_contiguous:
        raise ValueError("the C takes C-ordered float64 arrays")
    return array.ctypes.data_as(DOUBLES)


def c_array(values: object) -> np.ndarray | None:
    """``values`` as a C-ordered float64 array (itself when it is one already; None kept)."""
    return None if values is None else np.ascontiguousarray(values, dtype=np.float64)
