"""The NMPC's estimator and terminal weight as compiled C (``nmpc_estimate.c``), called on numpy arrays.

The twins of :mod:`stewart_fmu.control.kalman` (transition, gain and covariance, update) and
:func:`stewart_fmu.control.riccati.solve_dare`, compiled into the native real-time iteration's
library (:func:`~stewart_fmu.native.nmpc_rti.compile_rti`); this binding is what they are
checked against the Python ones with.
"""

from __future__ import annotations

import ctypes
from pathlib import Path

import numpy as np

from stewart_fmu.control import kalman

_DOUBLES = ctypes.POINTER(ctypes.c_double)


def _pointer(array: np.ndarray) -> _DOUBLES:
    return array.ctypes.data_as(_DOUBLES)


def _c_array(values: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(values, dtype=np.float64)


class NativeEstimator:
    """The C estimator's functions.

    Parameters
    ----------
    library : Path
        The native real-time iteration's library (:func:`~stewart_fmu.native.nmpc_rti.compile_rti`).

    """

    def __init__(self, library: Path) -> None:
        lib = ctypes.CDLL(str(library))
        lib.kalman_transition.argtypes = [_DOUBLES, _DOUBLES, ctypes.c_double, _DOUBLES]
        lib.kalman_prepare_update.argtypes = [*[_DOUBLES] * 4, ctypes.c_int, _DOUBLES, _DOUBLES]
        lib.kalman_prepare_update.restype = ctypes.c_int
        lib.kalman_update.argtypes = [_DOUBLES, _DOUBLES, ctypes.c_int, _DOUBLES, _DOUBLES]
        lib.riccati_solve.argtypes = [ctypes.c_int, ctypes.c_int, *[_DOUBLES] * 4, ctypes.c_int, _DOUBLES]
        lib.riccati_solve.restype = ctypes.c_int
        self.library = lib

    def transition(self, a: np.ndarray, b: np.ndarray, sample_time: float) -> np.ndarray:
        """As :func:`kalman.transition`."""
        f = np.empty((kalman.SIZE, kalman.SIZE))
        a, b = _c_array(a), _c_array(b)
        self.library.kalman_transition(_pointer(a), _pointer(b), sample_time, _pointer(f))
        return f

    def prepare_update(
        self, covariance: np.ndarray, f: np.ndarray, process: np.ndarray, noise: np.ndarray, rows: slice
    ) -> tuple[np.ndarray, np.ndarray, bool]:
        """As :func:`kalman.prepare_update`, and whether the innovation's covariance was singular."""
        count = rows.stop - rows.start
        if rows.start != 0 or count not in (6, 12):
            raise ValueError(f"the measured rows are the first 6 or 12 entries, not {rows}")
        gain, after = np.empty((kalman.SIZE, count)), np.empty((kalman.SIZE, kalman.SIZE))
        inputs = [_c_array(m) for m in (covariance, f, process, noise)]
        singular = self.library.kalman_prepare_update(
            *(_pointer(m) for m in inputs), count, _pointer(gain), _pointer(after)
        )
        return gain, after, bool(singular)

    def update(self, prior: np.ndarray, gain: np.ndarray, measured: np.ndarray) -> np.ndarray:
        """As :func:`kalman.update`."""
        estimate = np.empty(kalman.SIZE)
        prior, gain, measured = _c_array(prior), _c_array(gain), _c_array(measured)
        self.library.kalman_update(
            _pointer(prior), _pointer(gain), gain.shape[1], _pointer(measured), _pointer(estimate)
        )
        return estimate

    def solve_dare(
        self, a: np.ndarray, b: np.ndarray, q: np.ndarray, r: np.ndarray, max_iterations: int = 100
    ) -> np.ndarray | None:
        """As :func:`~stewart_fmu.control.riccati.solve_dare`; None where that raises (no stabilising solution)."""
        a, b, q, r = (_c_array(m) for m in (a, b, q, r))
        n, m = b.shape
        p = np.empty((n, n))
        failed = self.library.riccati_solve(n, m, *(_pointer(x) for x in (a, b, q, r)), max_iterations, _pointer(p))
        return None if failed else p
