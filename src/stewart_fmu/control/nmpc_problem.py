"""The NMPC's optimal control problem: horizon, bounds, prediction model and the objective of eq. 15.

The objective is declared once, in :class:`StageCost`, over nodes ``j = 1..N`` and intervals
``j = 0..N-1``::

    sum ||y_j - r_j||^2_Q + ||u_j - u_s,j||^2_R + ||du_j||^2_S + ||s||^2_T  (+ terminal cost)

with the pose ``y_j`` at nodes ``1..N-1`` weighted by Q, the whole state at node N by the
terminal weight ``P``, the force change ``du_0 = u_0 - u_prev`` free when there is no previous
force, and the slack ``s`` of the soft bounds weighted by T. Each solver takes it from here:
the Riccati recursion its stage weights (:meth:`StageCost.fill_riccati`), the condensed QP its
Hessian and gradient (:meth:`StageCost.condensed`), IPOPT its ``Opti`` expression
(:meth:`StageCost.opti_cost`).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import casadi as ca
import numpy as np

from stewart_fmu.control.buffered import BufferedFunction
from stewart_fmu.control.nmpc_settings import NmpcSettings
from stewart_fmu.model.parameters import PlatformParameters


@dataclass(frozen=True)
class StageCost:
    """The objective of eq. 15 for one setting (weights in SI: 1/m^2, 1/rad^2, 1/N^2)."""

    settings: NmpcSettings

    @property
    def horizon(self) -> int:
        """Number of intervals N."""
        return self.settings.horizon

    @functools.cached_property
    def slack_weight(self) -> np.ndarray:
        """T on the slack of the six soft pose bounds and the six soft leg bounds (1/m^2)."""
        s = self.settings
        return np.r_[np.full(6, s.T_pose), np.full(6, s.T_leg)]

    @functools.cached_property
    def state_weight(self) -> np.ndarray:
        """The stage weight on a whole state (12x12): Q on the pose, nothing on the rates."""
        return np.diag(np.concatenate([self.settings.Q, np.zeros(6)]))

    @functools.cached_property
    def difference(self) -> np.ndarray:
        """``D`` with ``du = D U - [u_prev, 0, ...]`` for the stacked forces ``U`` (6N)."""
        nu = 6 * self.horizon
        return np.eye(nu) - np.eye(nu, k=-6)

    @functools.cached_property
    def _force_terms(self) -> tuple[np.ndarray, np.ndarray]:
        """``R + D^T S D`` (1/N^2), and the same without the weight on the first change."""
        s, n = self.settings, self.horizon
        r, change = np.tile(s.R, n), np.tile(s.S, n)
        first_free = change.copy()
        first_free[:6] = 0.0
        d = self.difference
        return np.diag(r) + d.T @ (change[:, None] * d), np.diag(r) + d.T @ (first_free[:, None] * d)

    # -- the Riccati recursion -----------------------------------------------------------------
    def fill_riccati(self, matrices: BufferedFunction, first: BufferedFunction, solve: BufferedFunction) -> None:
        """Set the stage weights of the recursion's functions (see :mod:`stewart_fmu.control.lq_steps`).

        ``matrices`` runs the Riccati equation over stages 1..N-1, ``first`` over stage 0 and
        ``solve`` the vectors and the forward pass over all N. Node 0 is measured: no pose
        cost. Stage 0's change weight depends on whether there is a previous force and is set
        at each step (:meth:`first_change_weight`).
        """
        s, n = self.settings, self.horizon
        matrices.input("on")[:] = 1.0
        first.input("on")[:] = 0.0
        solve.input("on")[:] = np.r_[0.0, np.ones(n - 1)]
        matrices.input("s")[:] = s.S[:, None]
        for function in (matrices, first, solve):
            function.input("q")[:] = s.Q[:, None]
            function.input("r")[:] = s.R[:, None]

    def first_change_weight(self, previous_force: np.ndarray | None) -> np.ndarray | float:
        """S on the first change ``u_0 - u_prev``: zero (free) when there is no previous force."""
        return 0.0 if previous_force is None else self.settings.S

    # -- the condensed QP ----------------------------------------------------------------------
    def condensed(
        self,
        sensitivity: np.ndarray,
        free: np.ndarray,
        target: np.ndarray,
        hold: np.ndarray,
        terminal: np.ndarray,
        previous_force: np.ndarray | None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Hessian ``H`` and gradient ``g`` of the objective in the stacked forces ``U`` (6N).

        The predicted states are ``X_j = free_j + G_j U`` (``sensitivity`` G: N x 12 x 6N,
        ``free``: N x 12); ``target`` (N, 12) is the reference at nodes 1..N, ``hold`` (N, 6)
        the forces ``u_s``. The objective is ``U^T H U + 2 g^T U`` plus a constant.
        """
        n = self.horizon
        nu = 6 * n
        tracked = n - 1  # nodes 1..N-1 carry the stage cost, node N the terminal weight
        g_pose = sensitivity[:tracked, :6, :].reshape(-1, nu)
        q_weight = np.tile(self.settings.Q, tracked)
        residual = (target[:tracked, :6] - free[:tracked, :6]).ravel()
        hessian = g_pose.T @ (q_weight[:, None] * g_pose)
        gradient = -g_pose.T @ (q_weight * residual)
        g_last = sensitivity[-1]
        hessian += g_last.T @ terminal @ g_last
        gradient -= g_last.T @ terminal @ (target[-1] - free[-1])
        gradient -= np.tile(self.settings.R, n) * hold.ravel()
        with_change, first_free = self._force_terms
        if previous_force is None:
            hessian += first_free
        else:
            hessian += with_change
            gradient[:6] -= self.settings.S * previous_force  # D^T S (e = [u_prev, 0, ...]) = [S u_prev, 0, ...]
        return hessian, gradient

    # -- the Opti problem ----------------------------------------------------------------------
    def opti_cost(
        self,
        states: ca.MX,
        target: ca.MX,
        forces: ca.MX,
        hold: ca.MX,
        changes: ca.MX,
        changes_first: ca.MX,
        terminal: ca.MX,
        slack: ca.MX,
    ) -> ca.MX:
        """The objective as a CasADi expression of ``Opti`` variables and parameters.

        ``states`` (12 x N) are the predicted states at nodes 1..N, ``target`` (12 x N) the
        reference there, ``forces`` and ``hold`` (6 x N), ``changes`` (6 x N) the force changes
        from the previous force on, ``changes_first`` 1 or 0 (whether there is a previous
        force), ``terminal`` the 12x12 weight ``P``, ``slack`` the 12 slacks.
        """
        n = self.horizon
        s = self.settings
        error = states - target
        q, r, w = ca.DM(s.Q), ca.DM(s.R), ca.DM(s.S)
        cost = ca.sum1(ca.sum2(ca.repmat(q, 1, n - 1) * error[:6, :-1] ** 2))
        cost += error[:, -1].T @ terminal @ error[:, -1]
        cost += ca.sum1(ca.sum2(ca.repmat(r, 1, n) * (forces - hold) ** 2))
        cost += changes_first * ca.sum1(w * changes[:, 0] ** 2)
        cost += ca.sum1(ca.sum2(ca.repmat(w, 1, n - 1) * changes[:, 1:] ** 2))
        cost += ca.sum1(ca.DM(self.slack_weight) * slack**2)
        return cost


@dataclass(frozen=True)
class NmpcProblem:
    """What the NMPC solves: its settings (weights, bounds, horizon) and its prediction model's parameters."""

    settings: NmpcSettings
    params: PlatformParameters

    @functools.cached_property
    def p(self) -> np.ndarray:
        """The prediction model's parameter vector."""
        return self.params.to_vector()

    @functools.cached_property
    def cost(self) -> StageCost:
        """The objective of eq. 15."""
        return StageCost(self.settings)
