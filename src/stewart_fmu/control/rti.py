"""The real-time iteration: one Gauss-Newton SQP step per sample, warm started from the shifted plan.

It joins the shooting intervals (:mod:`shooting`) and the staged QP (:mod:`staged_qp`) into
the solver that :class:`~stewart_fmu.control.nmpc.Nmpc` runs, in two phases: the preparation
(:meth:`RealTimeIteration.prepare_next`: the shifted plan, every interval's end state, the
sensitivities of the first, at the state predicted for the next measurement, and of others in
turn, the leg lengths at the predicted nodes, the Riccati equation over the other stages) and
the feedback (:meth:`RealTimeIteration.intervals`, the prepared ones, and
:meth:`RealTimeIteration.solve`, whose QP starts the first interval from the measurement).
"""

from __future__ import annotations

import dataclasses
from typing import Protocol

import numpy as np

from stewart_fmu.control.anderson import AndersonMixing
from stewart_fmu.control.intervals import ShootingIntervals
from stewart_fmu.control.nmpc_functions import NmpcFunctions
from stewart_fmu.control.nmpc_memory import NmpcMemory
from stewart_fmu.control.nmpc_problem import NmpcProblem
from stewart_fmu.control.shooting import Shooting
from stewart_fmu.control.staged_qp import QpAnswer, StagedQp

CONVERGED_CHANGE = 1e-10
"""The largest change of a force (N) or predicted state (SI) at which a converging solve stops."""
MAX_ITERATIONS = 100
"""The most QPs a converging solve runs."""

Guess = tuple[np.ndarray, np.ndarray]
"""A plan (N, 6) and its states (N + 1, 12) to start a first step from."""


class NmpcSolver(Protocol):
    """What the controller needs of a solver of its problem (built per setting)."""

    problem: NmpcProblem

    def prepare_next(self, memory: NmpcMemory) -> None:
        """Do the next step's work that needs no measurement."""

    def disturbance_changed(self, memory: NmpcMemory, change: np.ndarray) -> None:
        """The disturbance estimate changed by ``change`` (6, N) since the preparation."""

    def intervals(
        self, memory: NmpcMemory, x0: np.ndarray, hold: np.ndarray, guess: Guess | None = None
    ) -> ShootingIntervals:
        """The step's linearisation points from the measured ``x0`` (``hold``: the forces ``u_s``).

        ``guess``: a first step's plan and states solved ahead, to start from.
        """

    def solve(
        self, memory: NmpcMemory, x0: np.ndarray, intervals: ShootingIntervals, target: np.ndarray, hold: np.ndarray
    ) -> QpAnswer:
        """The step's forces and predicted states, or why not."""

    def solve_converged(
        self,
        memory: NmpcMemory,
        x0: np.ndarray,
        intervals: ShootingIntervals,
        target: np.ndarray,
        hold: np.ndarray,
        iterations: int = MAX_ITERATIONS,
    ) -> QpAnswer:
        """As :meth:`solve`, iterated until the plan is the solution (a first step); ``iterations`` QPs at most."""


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

    def prepare_next(self, memory: NmpcMemory) -> None:
        """Prepare the intervals of the next sample."""
        if memory.next is not None or memory.plan is None or memory.model_a is None:
            return  # prepared already, or nothing to start from (the next step linearises every interval)
        for model in (memory.model_a, memory.model_b):
            model[:-1] = model[1:]  # interval j + 1 of this step is interval j of the next
        plan = np.vstack([memory.plan[1:], memory.plan[-1:]])  # the new last interval: a copy of the old
        states = np.vstack([memory.states[1:], memory.states[-1:]])  # row 0: the next measurement, predicted
        memory.next = intervals = self.shooting.linearise_next(memory, plan, states)
        if memory.terminal_weight is not None:
            intervals.values, intervals.gains, intervals.inverses = self.qp.riccati_matrices(
                memory.terminal_weight, memory.model_a[1:], memory.model_b[1:]
            )

    def disturbance_changed(self, memory: NmpcMemory, change: np.ndarray) -> None:
        """Move the prepared end states with a new disturbance estimate, to first order (``B`` times the change).

        They were integrated with the estimate of the step before.
        """
        prepared = memory.next
        if prepared is not None and memory.model_b is not None:
            prepared.ends += memory.model_b @ change

    def intervals(
        self, memory: NmpcMemory, x0: np.ndarray, hold: np.ndarray, guess: Guess | None = None
    ) -> ShootingIntervals:
        """The step's intervals: as prepared (the QP starts the first from ``x0``), else all now.

        A first step given a plan solved ahead (``guess``: plan and states) linearises every
        interval exactly at it, as the converging iteration's later iterates are.
        """
        intervals, memory.next = memory.next, None
        if intervals is not None:
            return intervals
        if guess is not None:
            plan, states = guess
            return self.shooting.linearise_every(memory, plan, np.vstack([x0[None, :], states[1:]]), exact=True)
        return self.shooting.linearise_all(memory, x0, hold)

    def solve(
        self, memory: NmpcMemory, x0: np.ndarray, intervals: ShootingIntervals, target: np.ndarray, hold: np.ndarray
    ) -> QpAnswer:
        """The staged QP from the intervals' linearisation points."""
        return self.qp.solve(memory, x0, intervals, target, hold)

    def solve_converged(
        self,
        memory: NmpcMemory,
        x0: np.ndarray,
        intervals: ShootingIntervals,
        target: np.ndarray,
        hold: np.ndarray,
        iterations: int = MAX_ITERATIONS,
    ) -> QpAnswer:
        """SQP iterations from ``intervals`` until the plan and its states are a fixed point.

        Every iteration after the first relinearises every interval at the last iterate, so the
        fixed point is the problem's solution (an inexact model would move it); Anderson mixing
        (:mod:`anderson`) makes the iteration converge where plain Gauss-Newton steps circle it.
        It stops when no force (N) nor predicted state (m, rad, m/s, rad/s) moves by more than
        :data:`CONVERGED_CHANGE`, after ``iterations`` QPs (a bound below
        :data:`MAX_ITERATIONS` is the caller's budget, reached without a message), or at a failed
        QP (then with the last solved answer, or the failure if there is none). The intervals'
        models are those of the last QP's linearisation point.
        """
        n = self.problem.settings.horizon
        mixing = AndersonMixing()
        answer = self.qp.solve(memory, x0, intervals, target, hold)
        iterate = np.concatenate([intervals.plan.ravel(), intervals.states[1:].ravel()])
        done = 1
        while answer.forces is not None:
            image = np.concatenate([answer.forces, answer.predicted.ravel()])
            change = float(np.max(np.abs(image - iterate)))
            if change <= CONVERGED_CHANGE:
                return dataclasses.replace(answer, iterations=done)
            if done == iterations:
                if iterations < MAX_ITERATIONS:  # the budget, spent: the real-time iteration goes on from here
                    return dataclasses.replace(answer, iterations=done)
                message = f"the first plan did not converge in {done} iterations (last change {change:.3g})"
                return dataclasses.replace(answer, iterations=done, message=message)
            iterate = mixing.next(iterate, image)
            plan, states = iterate[: 6 * n].reshape(n, 6), iterate[6 * n :].reshape(n, 12)
            intervals = self.shooting.linearise_every(memory, plan, np.vstack([x0[None, :], states]), exact=True)
            trial = self.qp.solve(memory, x0, intervals, target, hold)
            done += 1
            if trial.forces is None:  # keep the last solved plan (the models are then one iterate on)
                message = f"iteration {done} of the first plan failed ({trial.message}): kept the one before"
                return dataclasses.replace(answer, iterations=done, message=message)
            answer = trial
        return answer
