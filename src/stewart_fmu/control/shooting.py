"""The NMPC's shooting intervals: where each step linearises, and which intervals it relinearises.

Every interval's end state is the exact RK4 step from its linearisation point (the defects),
but only two intervals get fresh transition matrices per step: the first and, in turn,
``relinearise - 1`` others (the cursor); the rest keep theirs from an earlier step, shifted
along with the plan (interval ``j + 1`` of the last step covers the time of interval ``j`` of
this one). All of that is the preparation: the first interval is linearised at the state the
last step predicted for the next measurement, and the QP starts it from the measured state,
off that point (the real-time iteration's initial value embedding: the step's feedback
linearises nothing). Like the frozen Jacobian within an interval, that changes the
Gauss-Newton step and, a little, the point it would converge to; a converging solve (a first
step) relinearises every interval with RK4's exact sensitivities.
"""

from __future__ import annotations

import numpy as np

from stewart_fmu.control.buffered import BufferedFunction
from stewart_fmu.control.intervals import ShootingIntervals
from stewart_fmu.control.nmpc_functions import NmpcFunctions
from stewart_fmu.control.nmpc_memory import NmpcMemory
from stewart_fmu.control.nmpc_problem import NmpcProblem


def next_fresh(memory: NmpcMemory, fresh: int, horizon: int) -> tuple[np.ndarray, np.ndarray]:
    """The intervals the preparation linearises, and the rest, which get their end states alone.

    The first, and ``fresh - 1`` others in turn: the memory's cursor moves on past them.
    """
    others = (int(memory.cursor) + np.arange(fresh - 1)) % (horizon - 1) + 1
    memory.cursor = np.array(int(others[-1]))
    return np.concatenate([[0], others]), np.setdiff1d(np.arange(1, horizon), others)


class Shooting:
    """The interval functions of one horizon, bound to numpy buffers (rebuilt when the settings change).

    Parameters
    ----------
    functions : NmpcFunctions
        The prediction model's functions.
    problem : NmpcProblem
        Horizon, sample time, relinearisation count and the model's parameters.

    """

    def __init__(self, functions: NmpcFunctions, problem: NmpcProblem) -> None:
        self.problem = problem
        n = problem.settings.horizon
        self.fresh = min(problem.settings.relinearise, n)
        # Linearised intervals: all of them (cold); the first and others in turn (preparation).
        self.stage_all = BufferedFunction(functions.stage.map(n))
        self.stage_exact = BufferedFunction(functions.exact_stage.map(n))  # (a converging solve's)
        self.stage_fresh = BufferedFunction(functions.stage.map(self.fresh))
        self.interval_map = BufferedFunction(functions.interval.map(n - self.fresh)) if self.fresh < n else None
        self.legs_map = BufferedFunction(functions.legs.map(n))
        self.rollout = BufferedFunction(functions.interval.mapaccum(n))

    def run_interval(
        self, function: BufferedFunction, states: np.ndarray, forces: np.ndarray, disturbance: np.ndarray
    ) -> list[np.ndarray]:
        """Call an interval-shaped function ``(x, u, m, h)`` (a map, or the rollout's mapaccum).

        ``states`` (k, 12) and ``forces`` (k, 6) are one row per interval (the rollout takes
        one start state); the model is driven by the forces plus the estimated ``disturbance``
        (6, N). The outputs are the function's arrays, one column per interval.
        """
        function.inputs[0][:] = states.T
        function.inputs[1][:] = (forces + disturbance).T
        function.inputs[2][:] = self.problem.model_vector[:, None]
        function.inputs[3][:] = self.problem.settings.sample_time
        function()
        return function.outputs

    def points(self, memory: NmpcMemory, x0: np.ndarray, hold: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Forces (N, 6) and states (N + 1, 12) to linearise at, from ``x0``, when none were prepared.

        The shifted plan, or without a plan a rollout of ``hold`` (clipped to the bounds).
        """
        if memory.plan is None:
            plan = np.clip(hold, *self.problem.force_range)
            rolled = self.run_interval(self.rollout, x0[None, :], plan, memory.disturbance)[0]
            return plan, np.vstack([x0[None, :], rolled.T])
        plan = np.vstack([memory.plan[1:], memory.plan[-1:]])
        return plan, np.vstack([x0[None, :], memory.states[2:], memory.states[-1:]])

    def at_points(self, plan: np.ndarray, states: np.ndarray) -> ShootingIntervals:
        """The intervals at ``plan`` and ``states`` with the leg lengths at nodes 1..N; no end state yet."""
        n = self.problem.settings.horizon
        legs = self.legs_map
        legs.inputs[0][:] = states[1:].T
        legs.inputs[1][:] = self.problem.model_vector[:, None]
        legs()
        return ShootingIntervals(
            plan=plan,
            states=states,
            ends=np.full((n, 12), np.nan),
            lengths=legs.outputs[0].T.copy(),
            leg_jacobians=legs.outputs[1].reshape(6, n, 6).transpose(1, 0, 2).copy(),
        )

    def linearise(
        self, memory: NmpcMemory, intervals: ShootingIntervals, which: np.ndarray, stage: BufferedFunction
    ) -> None:
        """End states and fresh transition matrices of the intervals ``which`` (``stage`` maps that many)."""
        count = which.size
        x_next, a, b = self.run_interval(stage, intervals.states[which], intervals.plan[which], memory.disturbance)
        memory.model_a[which] = a.reshape(12, count, 12).transpose(1, 0, 2)
        memory.model_b[which] = b.reshape(12, count, 6).transpose(1, 0, 2)
        intervals.ends[which] = x_next.T

    def linearise_all(self, memory: NmpcMemory, x0: np.ndarray, hold: np.ndarray) -> ShootingIntervals:
        """Every interval linearised now, from ``x0`` (a cold step: no models to start from).

        Copying the first interval's sensitivities to the rest instead drove a leg out of its
        stroke with a 1 N per step force-change bound.
        """
        return self.linearise_every(memory, *self.points(memory, x0, hold))

    def linearise_every(
        self, memory: NmpcMemory, plan: np.ndarray, states: np.ndarray, exact: bool = False
    ) -> ShootingIntervals:
        """Every interval at ``plan`` (N, 6) and ``states`` (N + 1, 12): end states and fresh models.

        ``exact``: RK4's own transition matrices rather than the frozen linearisation's.
        """
        n = self.problem.settings.horizon
        memory.model_a, memory.model_b = np.empty((n, 12, 12)), np.empty((n, 12, 6))
        intervals = self.at_points(plan, states)
        self.linearise(memory, intervals, np.arange(n), self.stage_exact if exact else self.stage_all)
        return intervals

    def linearise_next(self, memory: NmpcMemory, plan: np.ndarray, states: np.ndarray) -> ShootingIntervals:
        """The next step's intervals at ``plan`` and ``states``: the first and ``relinearise - 1`` others linearised.

        Every end state is exact; row 0 of ``states`` is the next measurement, predicted.
        """
        intervals = self.at_points(plan, states)
        fresh, kept = next_fresh(memory, self.fresh, self.problem.settings.horizon)
        self.linearise(memory, intervals, fresh, self.stage_fresh)
        if kept.size:  # the other intervals' end states, without their sensitivities
            ends = self.run_interval(self.interval_map, states[kept], plan[kept], memory.disturbance)[0]
            intervals.ends[kept] = ends.T
        return intervals
