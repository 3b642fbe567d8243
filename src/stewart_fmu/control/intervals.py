"""One step's shooting intervals at their linearisation points: what the preparation hands the feedback.

A plain record, so that the controller's memory (:mod:`nmpc_memory`), which keeps the prepared
intervals, and the shooting that makes them (:mod:`shooting`) both build on it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class ShootingIntervals:
    """One step's shooting intervals at their linearisation points (what the preparation makes).

    Their transition matrices are the memory's ``model_a`` and ``model_b``.
    """

    plan: np.ndarray
    """Forces (N, 6) to linearise at (N)."""
    states: np.ndarray
    """States (N + 1, 12) to linearise at; row 0 is the measured state once the step has it."""
    ends: np.ndarray
    """Each interval's end state (N, 12), the nonlinear RK4 step; row 0 once the step has it."""
    lengths: np.ndarray
    """Leg lengths (N, 6) at nodes 1..N (m)."""
    leg_jacobians: np.ndarray
    """Their Jacobians ``dL/dq`` (N, 6, 6)."""
    values: np.ndarray | None = None
    """The Riccati equation at nodes 1..N-1: the value ``W`` (18 x 18 (N - 1)),"""
    gains: np.ndarray | None = None
    """... the gains ``K`` (6 x 18 (N - 1)) ..."""
    inverses: np.ndarray | None = None
    """... and ``H_inv`` (6 x 6 (N - 1)); None until prepared (and after new weights)."""

    @property
    def riccati(self) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
        """``(values, gains, inverses)``, or None when not prepared."""
        return None if self.values is None else (self.values, self.gains, self.inverses)

    def forget_riccati(self) -> None:
        """Drop the prepared Riccati matrices (they were made with other weights)."""
        self.values = self.gains = self.inverses = None
