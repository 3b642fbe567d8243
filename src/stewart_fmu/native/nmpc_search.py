"""The NMPC's loop-delay search and Anderson mixing as compiled C (``nmpc_search.c``), on numpy arrays.

The twins of :class:`~stewart_fmu.control.loop_delay.LoopDelaySearch` and
:class:`~stewart_fmu.control.anderson.AndersonMixing`, compiled into the native real-time
iteration's library (:func:`~stewart_fmu.native.nmpc_rti.compile_rti`); this binding is what
they are checked against the Python ones with.
"""

from __future__ import annotations

import ctypes

import numpy as np

from stewart_fmu.control.anderson import DAMPING, DEPTH
from stewart_fmu.control.loop_delay import HYPOTHESES
from stewart_fmu.control.nmpc_memory import NmpcMemory
from stewart_fmu.native.c_arrays import DOUBLES, c_array, pointer
from stewart_fmu.native.nmpc_rti import NativeRti


class _DelaySearch(ctypes.Structure):
    _fields_ = [
        ("found", ctypes.c_int),
        ("candidate", ctypes.c_int),
        ("count", ctypes.c_int),
        ("confirmed", ctypes.c_int),
        ("disturbances", ctypes.c_double * (HYPOTHESES * 6)),
        ("scores", ctypes.c_double * HYPOTHESES),
        ("rate_changes", ctypes.c_double * (HYPOTHESES * 6)),
    ]


class NativeDelaySearch:
    """The C delay search, read from and written back to an :class:`NmpcMemory` (its fields' layout).

    Parameters
    ----------
    native : NativeRti
        The C real-time iteration whose model predicts (its library holds the search).
    differenced : bool
        Whether the measured rates are differences of the measured poses.

    """

    def __init__(self, native: NativeRti, differenced: bool = False) -> None:
        lib = native.library
        lib.delay_learn.argtypes = [ctypes.POINTER(_DelaySearch), *[DOUBLES] * 4, ctypes.c_double]
        lib.delay_learn.restype = ctypes.c_int
        lib.delay_predict.argtypes = [
            ctypes.POINTER(_DelaySearch),
            ctypes.c_void_p,
            DOUBLES,
            DOUBLES,
            ctypes.c_int,
            ctypes.c_int,
            DOUBLES,
        ]
        self.native = native
        self.differenced = differenced

    @staticmethod
    def _load(memory: NmpcMemory) -> _DelaySearch:
        search = _DelaySearch(
            int(memory.delay_found), int(memory.delay_candidate), int(memory.delay_count), int(memory.delay_confirmed)
        )
        search.disturbances[:] = memory.hypothesis_disturbances.ravel().tolist()
        search.scores[:] = memory.hypothesis_scores.tolist()
        if memory.hypothesis_rate_changes is not None:
            search.rate_changes[:] = memory.hypothesis_rate_changes.ravel().tolist()
        return search

    @staticmethod
    def _store(search: _DelaySearch, memory: NmpcMemory) -> None:
        memory.delay_found, memory.delay_candidate = np.array(search.found), np.array(search.candidate)
        memory.delay_count, memory.delay_confirmed = np.array(search.count), np.array(search.confirmed)
        memory.hypothesis_disturbances = np.array(search.disturbances[:]).reshape(HYPOTHESES, 6)
        memory.hypothesis_scores = np.array(search.scores[:])
        memory.hypothesis_rate_changes = np.array(search.rate_changes[:]).reshape(HYPOTHESES, 6)

    def learn(self, memory: NmpcMemory, measured: np.ndarray, force_limit: np.ndarray, sample_time: float) -> bool:
        """As :meth:`LoopDelaySearch.learn`."""
        if memory.hypothesis_predictions is None or memory.predicted_inverse is None:
            return False
        search = self._load(memory)
        arrays = [c_array(a) for a in (memory.hypothesis_predictions, memory.predicted_inverse, measured, force_limit)]
        changed = self.native.library.delay_learn(ctypes.byref(search), *(pointer(a) for a in arrays), sample_time)
        self._store(search, memory)
        return bool(changed)

    def predict(self, memory: NmpcMemory) -> None:
        """As :meth:`LoopDelaySearch.predict` (the model's parameters and sample time: the C solver's)."""
        if memory.measured is None or memory.forces_out is None or memory.hypothesis_disturbances is None:
            return
        search = self._load(memory)
        measured, forces = c_array(memory.measured), c_array(memory.forces_out)
        predictions = np.empty((HYPOTHESES, 12))
        self.native.library.delay_predict(
            ctypes.byref(search),
            self.native.solver,
            pointer(measured),
            pointer(forces),
            forces.shape[0],
            int(self.differenced),
            pointer(predictions),
        )
        self._store(search, memory)
        memory.hypothesis_predictions = predictions


class NativeAnderson:
    """The C Anderson mixing, as :class:`~stewart_fmu.control.anderson.AndersonMixing`.

    Parameters
    ----------
    native : NativeRti
        Its library holds the mixing.
    size : int
        Unknowns of the iteration.
    depth, damping
        As :class:`AndersonMixing`'s.

    """

    def __init__(self, native: NativeRti, size: int, depth: int = DEPTH, damping: float = DAMPING) -> None:
        lib = native.library
        lib.anderson_new.restype = ctypes.c_void_p
        lib.anderson_new.argtypes = [ctypes.c_int, ctypes.c_int, ctypes.c_double]
        lib.anderson_free.argtypes = [ctypes.c_void_p]
        lib.anderson_next.argtypes = [ctypes.c_void_p, DOUBLES, DOUBLES, DOUBLES]
        lib.anderson_next.restype = ctypes.c_int
        self.library = lib
        self.size = size
        self._mixing = lib.anderson_new(size, depth, damping)
        if not self._mixing:
            raise ValueError(f"depth = {depth} must be in [0, 23] and damping = {damping} in (0, 1]")

    def __del__(self) -> None:
        mixing, self._mixing = getattr(self, "_mixing", None), None
        if mixing:
            self.library.anderson_free(mixing)

    def next(self, iterate: np.ndarray, image: np.ndarray) -> np.ndarray:
        """As :meth:`AndersonMixing.next`."""
        iterate, image, step = c_array(iterate), c_array(image), np.empty(self.size)
        if self.library.anderson_next(self._mixing, pointer(iterate), pointer(image), pointer(step)):
            raise MemoryError("no memory for Anderson mixing's least squares")
        return step
