"""The NMPC's QPs (:class:`~stewart_fmu.control.staged_qp.StagedQp`) as compiled C, for a native NMPC.

CasADi generates the C of its DAQP solver for each QP, the same sparsity and options as the
Python NMPC's; it is compiled with DAQP's own sources (:mod:`stewart_fmu.native.daqp`), the
release CasADi's plugin runs, so the generated solver gives the plugin's answers.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import numpy as np

from stewart_fmu.control.buffered import BufferedFunction
from stewart_fmu.control.nmpc import Nmpc
from stewart_fmu.control.staged_qp import StagedQp
from stewart_fmu.model.compiled import CACHE_DIR, compile_function
from stewart_fmu.native.daqp import DAQP_VERSION, daqp_sources

QP_LIBRARY = "nmpc_qps"
"""Stem of the library (``<stem>_daqp<version>_<hash>.so`` in the cache)."""


@dataclass(frozen=True)
class SolvedQp:
    """A QP the NMPC solved: its function's name, its data by input name and the plugin's ``x``."""

    name: str
    data: dict[str, np.ndarray]
    x: np.ndarray


def record_qps(controller: Nmpc, into: list[SolvedQp]) -> None:
    """Append a copy of every QP ``controller`` solves from now on, with CasADi's answer, to ``into``.

    What a native solver is checked and timed on: the QPs of a real closed loop.
    """
    staged = controller.solver.qp
    solve = staged.run_qp

    def run_qp(qp: BufferedFunction) -> tuple[np.ndarray | None, str]:
        answer = solve(qp)
        data = {name: array.copy() for name, array in zip(qp.function.name_in(), qp.inputs, strict=True)}
        into.append(SolvedQp(qp.function.name(), data, qp.output("x").copy()))
        return answer

    staged.run_qp = run_qp


def qp_functions(staged: StagedQp) -> list[ca.Function]:
    """The tracking QP (the forces' range alone, then with the hard bounds) and the full QP (soft bounds and slacks)."""
    return [staged.qp_range.function, staged.qp_tracking.function, staged.qp.function]


def compile_qps(staged: StagedQp, cache_dir: Path = CACHE_DIR) -> tuple[Path | None, str]:
    """Compile :func:`qp_functions` with DAQP into ``cache_dir``: the library, or None and why.

    Raises
    ------
    DaqpUnavailableError
        DAQP's sources cannot be had here.

    """
    daqp = daqp_sources(cache_dir)
    stem = f"{QP_LIBRARY}_daqp{DAQP_VERSION.replace('.', '_')}"
    flags = ["-O3", *daqp.compiler_flags()]
    return compile_function(qp_functions(staged), cache_dir, stem, flags=flags, include=daqp.include_folders)
