"""The textbook baseline of the NMPC: the same problem written with CasADi's ``Opti``, solved by IPOPT.

:class:`IpoptSolver` is another solver of the same :class:`NmpcProblem` (its objective from the
same :class:`StageCost`); the controller around it is :class:`~stewart_fmu.control.nmpc.Nmpc`'s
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

from stewart_fmu.control.nmpc import Nmpc
from stewart_fmu.control.nmpc_functions import NmpcFunctions
from stewart_fmu.control.nmpc_memory import NmpcMemory
from stewart_fmu.control.nmpc_problem import NmpcProblem
from stewart_fmu.control.nmpc_settings import NmpcSettings
from stewart_fmu.control.shooting import Shooting, ShootingIntervals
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
        states, forces, slack = opti.variable(12, n + 1), opti.variable(6, n), opti.variable(12)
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

        # Element-wise constraints on vectors (Opti reads a matrix inequality as a semidefinite one).
        opti.subject_to(opti.bounded(s.F_min, ca.vec(forces), s.F_max))
        changes = ca.horzcat(forces[:, 0] - previous, forces[:, 1:] - forces[:, :-1])
        # The first change is bounded and weighted only when there is a previous force.
        opti.subject_to(opti.bounded(-s.dF_max, ca.vec(changes[:, 1:]), s.dF_max))
        first_bound = s.dF_max + 1e6 * (1 - changes_first)
        opti.subject_to(opti.bounded(-first_bound, changes[:, 0], first_bound))
        opti.subject_to(slack >= 0)
        pose = states[:6, 1:] + ca.repmat(bias, 1, n)
        opti.subject_to(ca.vec(pose - ca.repmat(ca.DM(s.pose_lower) - slack[:6], 1, n)) >= 0)
        opti.subject_to(ca.vec(ca.repmat(ca.DM(s.pose_upper) + slack[:6], 1, n) - pose) >= 0)
        lengths = ca.horzcat(*[self._model.leg_lengths(states[:6, j + 1], p) for j in range(n)])
        opti.subject_to(ca.vec(lengths - ca.repmat(problem.params.L_min - slack[6:], 1, n)) >= 0)
        opti.subject_to(ca.vec(ca.repmat(problem.params.L_max + slack[6:], 1, n) - lengths) >= 0)

        cost = problem.cost.opti_cost(states[:, 1:], target, forces, hold, changes, changes_first, terminal, slack)
        opti.minimize(cost)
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

    def intervals(self, memory: NmpcMemory, x0: np.ndarray, hold: np.ndarray) -> ShootingIntervals:
        """The points to start IPOPT from; it needs no linearisation."""
        return self.shooting.at_points(*self.shooting.points(memory, x0, hold))

    def solve_converged(
        self, memory: NmpcMemory, x0: np.ndarray, intervals: ShootingIntervals, target: np.ndarray, hold: np.ndarray
    ) -> QpAnswer:
        """As :meth:`solve`: every step is solved to convergence."""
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
        opti.set_initial(v["forces"], np.clip(plan, s.F_min, s.F_max).T)
        opti.set_initial(v["slack"], np.zeros(12))
        if self._accelerations is not None and memory.plan is not None:
            opti.set_initial(v["accelerations"], np.hstack([self._accelerations[:, 4:], self._accelerations[:, -4:]]))
        else:  # no solution yet: the stage accelerations from the rollout's velocity changes
            opti.set_initial(v["accelerations"], np.repeat(np.diff(states[:, 6:], axis=0).T / s.sample_time, 4, axis=1))
        if self._multipliers is not None:
            opti.set_initial(opti.lam_g, self._multipliers)
        solution = opti.solve_limited()  # a failure is reported by the stats, not raised
        stats = solution.stats()
        self.iterations.append(int(stats.get("iter_count", -1)))
        forces = np.clip(np.asarray(solution.value(v["forces"])).T, s.F_min, s.F_max)
        if not stats.get("success", False) or not np.all(np.isfinite(forces)):
            return QpAnswer(None, None, f"IPOPT failed ({stats.get('return_status', 'unknown')})")
        self._multipliers = np.asarray(solution.value(opti.lam_g)).ravel()
        self._accelerations = np.asarray(solution.value(v["accelerations"]))
        return QpAnswer(forces.ravel(), np.asarray(solution.value(v["states"])).T[1:])


def IpoptNmpc(  # noqa: N802 - reads as the controller it makes
    settings: NmpcSettings | None = None,
    params: PlatformParameters | None = None,
    functions: NmpcFunctions | None = None,
    derivatives: ResidualFunctions | None = None,
    tolerance: float = 1e-8,
    ipopt_options: dict | None = None,
) -> Nmpc:
    """An :class:`Nmpc` whose solver is :class:`IpoptSolver` (arguments as for both); its ``solver.iterations``."""

    def solver(functions: NmpcFunctions, problem: NmpcProblem) -> IpoptSolver:
        nonlocal derivatives
        made = IpoptSolver(functions, problem, derivatives, tolerance, ipopt_options)
        derivatives = made._derivatives  # built once, reused when the settings change
        return made

    return Nmpc(settings, params, functions, solver)
