"""The textbook baseline of the NMPC: the same problem written with CasADi's ``Opti``, solved by IPOPT.

:class:`IpoptSolver` is another solver of the same :class:`NmpcProblem` (its objective from the
same declaration); the controller around it is :class:`~stewart_fmu.control.nmpc.Nmpc`'s
(reference checks and preview, bias, ``u_s``, terminal weight, warm start from the shifted
plan), so the two differ only in how the optimal control problem of eq. 15 is solved: here by direct multiple shooting
(states, forces and the accelerations of RK4's stages as variables, the implicit dynamics
M a = rhs and the RK4 step as equality constraints: exactly RK4 on the same model),
IPOPT to convergence at every step with exact Hessians, warm started from the
shifted previous solution. It serves as the benchmark's baseline and as the "solved to
convergence" reference that the real-time iteration's tracking is compared with.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from stewart_fmu.control.intervals import ShootingIntervals
from stewart_fmu.control.nmpc import Nmpc
from stewart_fmu.control.nmpc_functions import NmpcFunctions
from stewart_fmu.control.nmpc_memory import NmpcMemory
from stewart_fmu.control.nmpc_problem import BOUNDS, COST_TERMS, Bound, CostTerm, NmpcProblem, StageMap
from stewart_fmu.control.nmpc_settings import NmpcSettings
from stewart_fmu.control.rti import Guess
from stewart_fmu.control.shooting import Shooting
from stewart_fmu.control.staged_qp import QpAnswer
from stewart_fmu.model.dynamics import dynamics_expressions
from stewart_fmu.model.model import StewartModel
from stewart_fmu.model.parameters import PlatformParameters

LIBRARY_NAME = "nmpc_baseline"
"""Name of the compiled library of :class:`ResidualFunctions`."""


@dataclass(frozen=True)
class ResidualFunctions:
    """The implicit dynamics at one RK4 stage, with the derivatives IPOPT needs.

    ``w = [q; q'; u; a]`` (m, rad, their rates, N, the accelerations). IPOPT solves
    ``M a = rhs`` along with everything else, so nothing differentiates a symbolic solve.

    Attributes
    ----------
    residual : casadi.Function
        ``w -> J^T u - N - G - Q_f - M a`` (6, in N and N m): zero where ``a`` is the acceleration.
    jacobian : casadi.Function
        ``(w, r) -> dr/dw`` (6x24), named and shaped as CasADi's own Jacobian so that a compiled
        ``residual`` (``casadi.external``) finds it.
    hessian : casadi.Function
        ``(w, mu) -> d2(mu^T r)/dw2`` (24x24): the stage's part of the Lagrangian's Hessian.
    parameters : tuple of float
        The platform parameter vector the functions were built for (its numbers are constants in them).

    """

    residual: ca.Function
    jacobian: ca.Function
    hessian: ca.Function
    parameters: tuple[float, ...]

    @classmethod
    def build(cls, params: PlatformParameters) -> ResidualFunctions:
        """The SX functions for the parameters ``params``."""
        vector = params.to_vector()
        w = ca.SX.sym("w", 24)
        terms = dynamics_expressions(w[:6], w[6:12], ca.DM(vector))
        inertial = ca.jtimes(ca.gradient(terms.kinetic, w[6:12]), w[6:12], w[18:])  # M a, as in NmpcFunctions
        r = terms.leg_jacobian.T @ w[12:18] - terms.coriolis - terms.gravity - terms.friction - inertial
        residual = ca.Function("nmpc_residual", [w], [ca.cse(r)], ["w"], ["r"])
        out = ca.SX.sym("out_r", 6)
        jacobian = ca.Function("jac_nmpc_residual", [w, out], [ca.cse(ca.jacobian(r, w))], ["w", "out_r"], ["jac_r_w"])
        mu = ca.SX.sym("mu", 6)
        hessian = ca.Function(
            "nmpc_residual_hessian", [w, mu], [ca.cse(ca.hessian(ca.dot(mu, r), w)[0])], ["w", "mu"], ["H"]
        )
        return cls(residual, jacobian, hessian, tuple(float(v) for v in vector))

    def all(self) -> list[ca.Function]:
        """What goes into the compiled library."""
        return [self.residual, self.jacobian, self.hessian]

    @classmethod
    def load(cls, library: str, params: PlatformParameters) -> ResidualFunctions:
        """The functions from a compiled library built for ``params`` (RuntimeError if it cannot load)."""
        residual = ca.external("nmpc_residual", library, {"enable_fd": False})
        jacobian = ca.external("jac_nmpc_residual", library)
        hessian = ca.external("nmpc_residual_hessian", library)
        return cls(residual, jacobian, hessian, tuple(float(v) for v in params.to_vector()))


class IpoptSolver:
    """The NMPC's problem solved to convergence by IPOPT at every step (a solver for :class:`Nmpc`).

    Parameters
    ----------
    functions : NmpcFunctions
        The prediction model's functions (for the first rollout and the leg lengths).
    problem : NmpcProblem
        Weights, bounds, horizon and the model's parameters.
    derivatives : ResidualFunctions, optional
        The implicit dynamics and their derivatives, for example compiled
        (:meth:`ResidualFunctions.load`); built for the problem's parameters (uncompiled)
        when omitted or built for other parameters.
    tolerance : float
        IPOPT's convergence tolerance ``tol``.
    ipopt_options : dict, optional
        More IPOPT options (for example ``{"print_level": 5}`` to watch it iterate).

    """

    def __init__(
        self,
        functions: NmpcFunctions,
        problem: NmpcProblem,
        derivatives: ResidualFunctions | None = None,
        tolerance: float = 1e-8,
        ipopt_options: dict | None = None,
    ) -> None:
        self.shooting = Shooting(functions, problem)
        self._model = StewartModel()  # SX functions: IPOPT differentiates the leg lengths too
        if derivatives is None or derivatives.parameters != tuple(problem.p):
            derivatives = ResidualFunctions.build(problem.params)
        self._derivatives = derivatives
        self._tolerance = tolerance
        self._ipopt_options = dict(ipopt_options or {})
        self._multipliers: np.ndarray | None = None
        self._accelerations: np.ndarray | None = None
        self.iterations: list[int] = []
        """IPOPT's iteration count at each step."""
        self._build(problem)

    @property
    def problem(self) -> NmpcProblem:
        """The problem solved."""
        return self.shooting.problem

    @problem.setter
    def problem(self, problem: NmpcProblem) -> None:
        self.shooting.problem = problem

    def _build(self, problem: NmpcProblem) -> None:
        s = problem.settings
        n, h = s.horizon, s.sample_time
        opti = ca.Opti()
        states, forces = opti.variable(12, n + 1), opti.variable(6, n)
        slack = opti.variable(problem.slack_weight.size)
        accelerations = opti.variable(6, 4 * n)  # of RK4's four stages in each interval
        x0, target, hold = opti.parameter(12), opti.parameter(12, n), opti.parameter(6, n)
        previous, changes_first = opti.parameter(6), opti.parameter()
        terminal, bias, p = opti.parameter(12, 12), opti.parameter(6), opti.parameter(len(problem.p))
        disturbance = opti.parameter(6)
        # RK4, exactly: stage states from the interval's start and the stage slopes (q', a), the
        # stage accelerations from the implicit dynamics, the end state from the four slopes.
        stage_states, ends = [], []
        for j in range(n):
            start = states[:, j]
            slopes, stage = [], start
            for k, weight in enumerate((0.5, 0.5, 1.0, None)):
                slope = ca.vertcat(stage[6:], accelerations[:, 4 * j + k])
                stage_states.append(stage)
                slopes.append(slope)
                if weight is not None:
                    stage = start + weight * h * slope
            ends.append(start + h / 6 * (slopes[0] + 2 * slopes[1] + 2 * slopes[2] + slopes[3]))
        stage_forces = ca.reshape(ca.repmat(forces + ca.repmat(disturbance, 1, n), 4, 1), 6, 4 * n)
        stages = ca.vertcat(ca.horzcat(*stage_states), stage_forces, accelerations)  # w of every stage
        # The residuals come first: their multipliers are then the first 24 N entries of lam_g.
        residuals = self._derivatives.residual.map(4 * n)(stages)
        opti.subject_to(ca.vec(residuals) == 0)
        opti.subject_to(states[:, 0] == x0)
        opti.subject_to(ca.vec(states[:, 1:] - ca.horzcat(*ends)) == 0)

        # The forces before each interval: the previous force (zero and free without one), then the plan's.
        before = ca.horzcat(previous, forces[:, :-1])
        horizon = OptiHorizon(states, forces, before, bias, changes_first, slack, p)
        opti.subject_to(slack >= 0)
        for bound in problem.bounds:
            for constraint in bound_constraints(opti, problem, bound, horizon, self._model.leg_lengths):
                opti.subject_to(constraint)
        opti.minimize(opti_cost(problem, states[:, 1:], target, forces, hold, before, changes_first, terminal, slack))
        lam_f, lam_g = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", opti.ng)
        hessian = self._lagrangian_hessian(opti, stages, residuals, lam_f, lam_g, n)
        opti.solver(
            "ipopt",
            {
                "print_time": False,
                "error_on_fail": False,
                "hess_lag": ca.Function("nlp_hess_l", [opti.x, opti.p, lam_f, lam_g], [ca.triu(hessian)]),
            },
            {
                "print_level": 0,
                "sb": "yes",
                "tol": self._tolerance,
                # Warm start: the shifted previous solution and its (unshifted) multipliers,
                # barely pushed from the bounds, with a small barrier parameter (20 -> 8
                # iterations per step, the same solutions).
                "warm_start_init_point": "yes",
                "mu_init": 1e-5,
                "warm_start_bound_push": 1e-6,
                "warm_start_mult_bound_push": 1e-6,
                "warm_start_slack_bound_push": 1e-6,
                "max_iter": 200,
                **self._ipopt_options,
            },
        )
        self._opti = opti
        self._symbols = {
            "states": states,
            "forces": forces,
            "accelerations": accelerations,
            "slack": slack,
            "x0": x0,
            "target": target,
            "hold": hold,
            "previous": previous,
            "changes_first": changes_first,
            "terminal": terminal,
            "bias": bias,
            "disturbance": disturbance,
            "p": p,
        }

    def _lagrangian_hessian(
        self, opti: ca.Opti, stages: ca.MX, residuals: ca.MX, lam_f: ca.MX, lam_g: ca.MX, n: int
    ) -> ca.MX:
        """The exact Hessian of the Lagrangian in the decision variables.

        CasADi's own for the objective and the leg lengths, the compiled stage Hessians for the
        residuals (CasADi would differentiate the residual twice in its virtual machine, a
        second per IPOPT iteration). The residuals are the first ``24 N`` constraints.
        """
        n_residual = 24 * n
        # (The residuals cut out of the graph: a compiled residual has no second derivatives.)
        others = ca.graph_substitute(opti.g, [residuals], [ca.MX.zeros(residuals.sparsity())])
        rest = lam_f * opti.f + ca.dot(lam_g[n_residual:], others[n_residual:])
        selection = ca.Function("selection", [opti.x], [ca.jacobian(ca.vec(stages), opti.x)])
        select = ca.DM(selection(np.zeros(opti.nx)))  # stages are linear in x: w = E x
        blocks = self._derivatives.hessian.map(4 * n)(stages, ca.reshape(lam_g[:n_residual], 6, 4 * n))
        stage_hessian = ca.diagcat(*ca.horzsplit(blocks, 24))
        return ca.hessian(rest, opti.x)[0] + select.T @ stage_hessian @ select

    def prepare_next(self, memory: NmpcMemory) -> None:
        """Nothing to prepare: IPOPT solves the whole problem at each step."""

    def disturbance_changed(self, memory: NmpcMemory, change: np.ndarray) -> None:
        """Nothing prepared to move: each solve reads the estimate."""

    def intervals(
        self, memory: NmpcMemory, x0: np.ndarray, hold: np.ndarray, guess: Guess | None = None
    ) -> ShootingIntervals:
        """The points to start IPOPT from; it needs no linearisation (nor a guess: it converges anyway)."""
        return self.shooting.at_points(*self.shooting.points(memory, x0, hold))

    def solve_converged(
        self,
        memory: NmpcMemory,
        x0: np.ndarray,
        intervals: ShootingIntervals,
        target: np.ndarray,
        hold: np.ndarray,
        iterations: int = 0,
    ) -> QpAnswer:
        """As :meth:`solve`: every step is solved to convergence (IPOPT's own iterations, not bounded here)."""
        return self.solve(memory, x0, intervals, target, hold)

    def solve(
        self, memory: NmpcMemory, x0: np.ndarray, intervals: ShootingIntervals, target: np.ndarray, hold: np.ndarray
    ) -> QpAnswer:
        """IPOPT from the shifted previous solution (or the rollout), to convergence."""
        s = self.problem.settings
        plan, states = intervals.plan, intervals.states
        opti, v = self._opti, self._symbols
        opti.set_value(v["x0"], x0)
        opti.set_value(v["target"], target.T)
        opti.set_value(v["hold"], hold.T)
        has_previous = memory.previous_force is not None
        opti.set_value(v["previous"], memory.previous_force if has_previous else np.zeros(6))
        opti.set_value(v["changes_first"], 1.0 if has_previous else 0.0)
        opti.set_value(v["terminal"], memory.terminal_weight)
        opti.set_value(v["bias"], memory.bias)
        opti.set_value(v["disturbance"], memory.disturbance)
        opti.set_value(v["p"], self.problem.p)
        opti.set_initial(v["states"], states.T)
        opti.set_initial(v["forces"], np.clip(plan, *self.problem.force_range).T)
        opti.set_initial(v["slack"], np.zeros(self.problem.slack_weight.size))
        if self._accelerations is not None and memory.plan is not None:
            opti.set_initial(v["accelerations"], np.hstack([self._accelerations[:, 4:], self._accelerations[:, -4:]]))
        else:  # no solution yet: the stage accelerations from the rollout's velocity changes
            opti.set_initial(v["accelerations"], np.repeat(np.diff(states[:, 6:], axis=0).T / s.sample_time, 4, axis=1))
        if self._multipliers is not None:
            opti.set_initial(opti.lam_g, self._multipliers)
        solution = opti.solve_limited()  # a failure is reported by the stats, not raised
        stats = solution.stats()
        self.iterations.append(int(stats.get("iter_count", -1)))
        forces = np.clip(np.asarray(solution.value(v["forces"])).T, *self.problem.force_range)
        if not stats.get("success", False) or not np.all(np.isfinite(forces)):
            return QpAnswer(None, None, f"IPOPT failed ({stats.get('return_status', 'unknown')})")
        self._multipliers = np.asarray(solution.value(opti.lam_g)).ravel()
        self._accelerations = np.asarray(solution.value(v["accelerations"]))
        return QpAnswer(forces.ravel(), np.asarray(solution.value(v["states"])).T[1:])


FIRST_STAGE_FREEDOM = 1e6
"""How far a bound on the previous force is widened at stage 0 when there is none (its units)."""


@dataclass(frozen=True)
class OptiHorizon:
    """The ``Opti`` problem's symbols over the horizon that the declared bounds read."""

    states: ca.MX
    """The states at nodes 0..N (12 x N + 1)."""
    forces: ca.MX
    """The forces (6 x N) ..."""
    before: ca.MX
    """... and the force before each interval (6 x N): the previous force, then the plan's."""
    bias: ca.MX
    """The pose's bias (6)."""
    changes_first: ca.MX
    """1 with a previous force, else 0."""
    slack: ca.MX
    """The soft bounds' slacks."""
    p: ca.MX
    """The model's parameter vector."""

    def values(self, quantity: StageMap) -> ca.MX:
        """A map over the horizon (m x N): of the states at nodes 1..N (the pose with the bias), or of the forces."""
        n = self.forces.shape[1]
        if quantity.on_state:
            offset = ca.repmat(ca.vertcat(self.bias, ca.DM.zeros(6)), 1, n)
            return ca.DM(quantity.c_x) @ (self.states[:, 1:] + offset)
        return ca.DM(quantity.c_u) @ self.forces + ca.DM(quantity.c_v) @ self.before


def bound_constraints(
    opti: ca.Opti, problem: NmpcProblem, bound: Bound, horizon: OptiHorizon, leg_lengths: ca.Function
) -> list[ca.MX]:
    """One declared bound as element-wise ``Opti`` constraints (vectors: Opti reads a matrix as semidefinite).

    A hard bound is one double-sided constraint per entry, a soft one two one-sided ones with
    its slack. ``leg_lengths`` is ``(q, p) -> L``, SX, so that IPOPT differentiates it.
    """
    n = horizon.forces.shape[1]
    low, high = (ca.repmat(ca.DM(v), 1, n) for v in problem.limits(bound))
    if bound.quantity is None:  # the leg lengths at nodes 1..N
        values = ca.horzcat(*[leg_lengths(horizon.states[:6, j + 1], horizon.p) for j in range(n)])
    else:
        values = horizon.values(bound.quantity)
    if bound.soft:
        offset = sum(b.size for b in problem.soft_bounds[: problem.soft_bounds.index(bound)])
        widening = ca.repmat(horizon.slack[offset : offset + bound.size], 1, n)
        return [ca.vec(values - (low - widening)) >= 0, ca.vec((high + widening) - values) >= 0]
    if bound.quantity.on_previous:  # no previous force: stage 0 is free
        free = FIRST_STAGE_FREEDOM * (1 - horizon.changes_first)
        return [
            opti.bounded(ca.vec(low[:, 1:]), ca.vec(values[:, 1:]), ca.vec(high[:, 1:])),
            opti.bounded(low[:, 0] - free, values[:, 0], high[:, 0] + free),
        ]
    return [opti.bounded(ca.vec(low), ca.vec(values), ca.vec(high))]


def opti_cost(
    problem: NmpcProblem,
    states: ca.MX,
    target: ca.MX,
    forces: ca.MX,
    hold: ca.MX,
    before: ca.MX,
    changes_first: ca.MX | float,
    terminal: ca.MX,
    slack: ca.MX,
) -> ca.MX:
    """The declared objective as a CasADi expression of ``Opti`` variables and parameters.

    ``states`` (12 x N) are the predicted states at nodes 1..N and ``target`` (12 x N) the
    reference there (the pose less the bias); ``forces``, ``hold`` (``u_s``) and ``before`` (the
    force before each interval, the previous force first) 6 x N; ``changes_first`` 1 or 0
    (whether there is a previous force); ``terminal`` the 12x12 weight ``P``; ``slack`` the
    soft bounds' slacks.
    """
    n = forces.shape[1]
    error = states - target
    cost = 0
    for term, weight in zip(problem.cost_terms, problem.term_weights, strict=True):
        quantity = term.quantity
        if quantity.on_state:  # nodes 1..N-1 (node N has the terminal weight)
            values = ca.DM(quantity.c_x) @ (error[:, :-1] if term.tracks else states[:, :-1])
            weights = ca.repmat(ca.DM(weight), 1, n - 1)
        else:
            values = ca.DM(quantity.c_u) @ (forces - hold if term.tracks else forces) + ca.DM(quantity.c_v) @ before
            weights = ca.repmat(ca.DM(weight), 1, n)
            if quantity.on_previous:  # stage 0 only with a previous force
                weights = ca.horzcat(changes_first * weights[:, 0], weights[:, 1:])
        cost += ca.sum1(ca.sum2(weights * values**2))
    cost += error[:, -1].T @ terminal @ error[:, -1]
    return cost + ca.sum1(ca.DM(problem.slack_weight) * slack**2)


def IpoptNmpc(  # noqa: N802 - reads as the controller it makes
    settings: NmpcSettings | None = None,
    params: PlatformParameters | None = None,
    functions: NmpcFunctions | None = None,
    derivatives: ResidualFunctions | None = None,
    tolerance: float = 1e-8,
    ipopt_options: dict | None = None,
    cost_terms: tuple[CostTerm, ...] = COST_TERMS,
    bounds: tuple[Bound, ...] = BOUNDS,
) -> Nmpc:
    """An :class:`Nmpc` whose solver is :class:`IpoptSolver` (arguments as for both); its ``solver.iterations``."""

    def solver(functions: NmpcFunctions, problem: NmpcProblem) -> IpoptSolver:
        nonlocal derivatives
        made = IpoptSolver(functions, problem, derivatives, tolerance, ipopt_options)
        derivatives = made._derivatives  # built once, reused when the settings change
        return made

    return Nmpc(settings, params, functions, solver, cost_terms, bounds)
