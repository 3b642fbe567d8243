"""One fixed list of an instance's Real variables, read or written every step through buffers made once.

fmpy's ``getReal`` and ``setReal`` build two ctypes arrays and a list on every call, and the
master makes a few such calls per component and step. For an FMI 2.0 instance this calls
``fmi2GetReal`` / ``fmi2SetReal`` (fmpy's checked wrappers: a failed call still raises
``FMICallException``) on a value-reference array and a numpy buffer made once; an FMI 3.0
instance goes through its own ``getReal`` / ``setReal``.
"""

from __future__ import annotations

import ctypes
from collections.abc import Sequence
from typing import Any

import numpy as np
from fmpy.fmi2 import FMU2Slave, fmi2Real, fmi2ValueReference


class RealValues:
    """The values of ``references`` (Real, in that order) of one instantiated ``slave``.

    Parameters
    ----------
    slave : FMU2Slave or Fmi3AsFmi2
        The instance (instantiated).
    references : sequence of int
        Value references of Real (FMI 3.0: Float64) variables.

    """

    def __init__(self, slave: Any, references: Sequence[int]) -> None:
        self.references = [int(r) for r in references]
        self.values = np.zeros(len(self.references))
        self._slave = slave
        self._direct = isinstance(slave, FMU2Slave) and bool(self.references)
        if self._direct:
            self._array = (fmi2ValueReference * len(self.references))(*self.references)
            self._buffer = self.values.ctypes.data_as(ctypes.POINTER(fmi2Real))

    def get(self) -> np.ndarray:
        """The values now (in a buffer the next :meth:`get` or :meth:`set` overwrites)."""
        if self._direct:
            self._slave.fmi2GetReal(self._slave.component, self._array, len(self.references), self._buffer)
        elif self.references:
            self.values[:] = self._slave.getReal(self.references)
        return self.values

    def set(self, values: np.ndarray) -> None:
        """Set the variables to ``values`` (one per reference)."""
        self.values[:] = values
        if self._direct:
            self._slave.fmi2SetReal(self._slave.component, self._array, len(self.references), self._buffer)
        elif self.references:
            self._slave.setReal(self.references, self.values.tolist())
