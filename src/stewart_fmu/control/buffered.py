"""Calling a CasADi function on preallocated numpy arrays, without converting them.

Converting numpy arrays to and from CasADi's ``DM`` costs more, for the NMPC's dense QP, than
solving it (docs/benchmarks.md). ``Function.buffer()`` instead reads the inputs from and
writes the outputs to memory that numpy owns.
"""

from __future__ import annotations

import casadi as ca
import numpy as np


class BufferedFunction:
    """A CasADi function with numpy arrays bound to its (densified) inputs and outputs.

    Write into :attr:`inputs` (arrays shaped like the function's inputs, column-major), call,
    read :attr:`outputs`. The arrays are reused on every call.

    Parameters
    ----------
    function : casadi.Function
        Any function.
    densify : bool
        Wrap ``function`` so that its outputs are dense (needed when they are sparse: the
        buffers hold every entry). Without it, the function is bound directly, so that its
        ``stats()`` (a QP solver's success flag) stay readable.

    """

    def __init__(self, function: ca.Function, densify: bool = True) -> None:
        if densify:
            symbols = [ca.MX.sym(function.name_in(i), function.size_in(i)) for i in range(function.n_in())]
            results = [ca.densify(r) for r in function.call(symbols)]
            function = ca.Function(
                f"{function.name()}_dense", symbols, results, function.name_in(), function.name_out()
            )
        self.function = function
        self._storage_in = [np.zeros(self.function.numel_in(i)) for i in range(self.function.n_in())]
        self._storage_out = [np.zeros(self.function.numel_out(i)) for i in range(self.function.n_out())]
        self.inputs = [s.reshape(self.function.size_in(i), order="F") for i, s in enumerate(self._storage_in)]
        self.outputs = [s.reshape(self.function.size_out(i), order="F") for i, s in enumerate(self._storage_out)]
        self._buffer, self._trigger = self.function.buffer()
        for i, storage in enumerate(self._storage_in):
            self._buffer.set_arg(i, memoryview(storage))
        for i, storage in enumerate(self._storage_out):
            self._buffer.set_res(i, memoryview(storage))

    def input(self, name: str) -> np.ndarray:
        """The array bound to input ``name``."""
        return self.inputs[self.function.index_in(name)]

    def output(self, name: str) -> np.ndarray:
        """The array bound to output ``name``."""
        return self.outputs[self.function.index_out(name)]

    def stats(self) -> dict:
        """Statistics of the last call (for a QP solver: ``success``, ``return_status``)."""
        return dict(self._buffer.stats())

    def __call__(self) -> int:
        """Evaluate; returns CasADi's return code (0 on success)."""
        self._trigger()
        return int(self._buffer.ret())
