"""The real-time iteration: one Gauss-Newton SQP step per sample, warm started from the shifted plan.

It joins the shooting intervals (:mod:`shooting`) and the staged QP (:mod:`staged_qp`) into
the solver that :class:`~stewart_fmu.control.nmpc.Nmpc` runs, in two phases: the preparation
(:meth:`RealTimeIteration.prepare_next`: the shifted plan, the other intervals' end states and
sensitivities, the leg lengths at the predicted nodes, the Riccati equation over the other
stages) and the feedback (:meth:`RealTimeIteration.intervals`, the first interval linearised
from the measurement, and :meth:`RealTimeIteration.solve`).
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from stewart_fmu.control.nmpc_functions import NmpcFunctions
from stewart_fmu.control.nmpc_memory import NmpcMemory
from stewart_fmu.control.nmpc_problem import NmpcProblem
from stewart_fmu.control.shooting import Shooting, ShootingIntervals
from stewart_fmu.control.staged_qp import QpAnswer, StagedQp


class NmpcSolver(Protocol):
    """What the controller needs of a solver of its problem (built per setting)."""

    problem: NmpcProblem

    def prepare_next(self, memory: NmpcMemory, shift: bool = True) -> None:
        """Do the next step's work that needs no measurement (``shift``: for the next sample)."""

    def disturbance_changed(self, memory: NmpcMemory, change: np.ndarray) -> None:
        """The disturbance estimate changed by ``change`` (6, N) since the preparation."""

    def intervals(self, memory: NmpcMemory, x0: np.ndarray, hold: np.ndarray) -> ShootingIntervals:
        """The step's linearisation points from the measured ``x0`` (``hold``: the forces ``u_s``)."""

    def solve(
        self, memory: NmpcMemory, x0: np.ndarray, intervals: ShootingIntervals, target: np.ndarray, hold: np.ndarray
    ) -> QpAnswer:
        """The step's forces and predicted states, or why not."""


class RealTimeIteration:
    """The real-time iteration's solver for one setting.

    Parameters
    ----------
    functions : NmpcFunctions
        The prediction model's functions.
    problem : NmpcProblem
        Weights, bounds, horizon and the model's parameters.

    """

    def __init__(self, functions: NmpcFunctions, problem: NmpcProblem) -> None:
        self.shooting = Shooting(functions, problem)
        self.qp = StagedQp(functions, problem)

    @property
    def problem(self) -> NmpcProblem:
        """The problem solved (new model parameters are set here; new settings build a new solver)."""
        return self.qp.problem

    @problem.setter
    def problem(self, problem: NmpcProblem) -> None:
        self.shooting.problem = self.qp.problem = problem

    def prepare_next(self, memory: NmpcMemory, shift: bool = True) -> None:
        """Prepare the intervals of the next sample (``shift``) or of the same one again."""
        if memory.next is not None or memory.plan is None or memory.model_a is None:
            return  # prepared already, or nothing to start from (the next step linearises every interval)
        if shift:
            for model in (memory.model_a, memory.model_b):
                model[:-1] = model[1:]  # interval j + 1 of this step is interval j of the next
            plan = np.vstack([memory.plan[1:], memory.plan[-1:]])  # the new last interval: a copy of the old
            states = np.vstack([memory.states[1:], memory.states[-1:]])  # row 0: replaced by the measurement
        else:
            plan, states = memory.plan, memory.states.copy()
        memory.next = intervals = self.shooting.linearise_others(memory, plan, states)
        if memory.terminal_weight is not None:
            intervals.values, intervals.gains, intervals.inverses = self.qp.riccati_matrices(
                memory.terminal_weight, memory.model_a[1:], memory.model_b[1:]
            )

    def disturbance_changed(self, memory: NmpcMemory, change: np.ndarray) -> None:
        """Move the prepared end states with a new disturbance estimate, to first order (``B`` times the change).

        They were integrated with the estimate of the step before; the first interval is
        linearised afresh, with the new one.
        """
        prepared = memory.next
        if prepared is not None and memory.model_b is not None:
            prepared.ends[1:] += memory.model_b[1:] @ change

    def intervals(self, memory: NmpcMemory, x0: np.ndarray, hold: np.ndarray) -> ShootingIntervals:
        """The step's intervals: as prepared, with the first linearised now from ``x0``, else all now."""
        intervals, memory.next = memory.next, None
        if intervals is not None:
            return self.shooting.linearise_first(memory, intervals, x0)
        return self.shooting.linearise_all(memory, x0, hold)

    def solve(
        self, memory: NmpcMemory, x0: np.ndarray, intervals: ShootingIntervals, target: np.ndarray, hold: np.ndarray
    ) -> QpAnswer:
        """The staged QP from the intervals' linearisation points."""
        return self.qp.solve(memory, x0, intervals, target, hold)
