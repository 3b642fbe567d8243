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
from stewart_fmu.native.c_arrays import DOUBLES, c_array, pointer


class NativeEstimator:
    """The C estimator's functions.

    Parameters
    ----------
    library : Path
        The native real-time iteration's library (:func:`~stewart_fmu.native.nmpc_rti.compile_rti`).

    """

    def __init__(self, library: Path) -> None:
        lib = ctypes.CDLL(str(library))
        lib.kalman_transition.argtypes = [DOUBLES, DOUBLES, ctypes.c_double, DOUBLES]
        lib.kalman_prepare_update.argtypes = [*[DOUBLES] * 4, ctypes.c_int, DOUBLES, DOUBLES]
        lib.kalman_prepare_update.restype = ctypes.c_int
        lib.kalman_update.argtypes = [DOUBLES, DOUBLES, ctypes.c_int, DOUBLES, DOUBLES]
        lib.riccati_solve.argtypes = [ctypes.c_int, ctypes.c_int, *[DOUBLES] * 4, ctypes.c_int, DOUBLES]
        lib.riccati_solve.restype = ctypes.c_int
        self.library = lib

    def transition(self, a: np.ndarray, b: np.ndarray, sample_time: float) -> np.ndarray:
        """As :func:`kalman.transition`."""
        f = np.empty((kalman.SIZE, kalman.SIZE))
        a, b = c_array(a), c_array(b)
        self.library.kalman_transition(pointer(a), pointer(b), sample_time, pointer(f))
        return f

    def prepare_update(
        self, covariance: np.ndarray, f: np.ndarray, process: np.ndarray, noise: np.ndarray, rows: slice
    ) -> tuple[np.ndarray, np.ndarray, bool]:
        """As :func:`kalman.prepare_update`, and whether the innovation's covariance was singular."""
        count = rows.stop - rows.start
        if rows.start != 0 or count not in (6, 12):
            raise ValueError(f"the measured rows are the first 6 or 12 entries, not {rows}")
        gain, after = np.empty((kalman.SIZE, count)), np.empty((kalman.SIZE, kalman.SIZE))
        inputs = [c_array(m) for m in (covariance, f, process, noise)]
        singular = self.library.kalman_prepare_update(
            *(pointer(m) for m in inputs), count, pointer(gain), pointer(after)
        )
        return gain, after, bool(singular)

    def update(self, prior: np.ndarray, gain: np.ndarray, measured: np.ndarray) -> np.ndarray:
        """As :func:`kalman.update`."""
        estimate = np.empty(kalman.SIZE)
        prior, gain, measured = c_array(prior), c_array(gain), c_array(measured)
        self.library.kalman_update(pointer(prior), pointer(gain), gain.shape[1], pointer(measured), pointer(estimate))
        return estimate

    def solve_dare(
        self, a: np.ndarray, b: np.ndarray, q: np.ndarray, r: np.ndarray, max_iterations: int = 100
    ) -> np.ndarray | None:
        """As :func:`~stewart_fmu.control.riccati.solve_dare`; None where that raises (no stabilising solution)."""
        a, b, q, r = (c_array(m) for m in (a, b, q, r))
        n, m = b.shape
        p = np.empty((n, n))
        failed = self.library.riccati_solve(n, m, *(pointer(x) for x in (a, b, q, r)), max_iterations, pointer(p))
        return None if failed else p
