"""Anderson acceleration of a fixed-point iteration ``z = g(z)``, damped and restarted when it stalls.

The NMPC's Gauss-Newton iteration does not converge on its own on a first step from rest: the
friction's steep ``tanh`` at zero joint rate makes the Gauss-Newton map overshoot, and plain
iterates circle the solution. A damped step (half the way) converges, slowly; Anderson's
combination of the last few steps converges in about as many iterations as the plain one would
need were it contracting. The NMPC mixes the last 8 undamped steps: fewer QPs than 5 steps
damped by half, to the same fixed point (docs/design.md).
"""

from __future__ import annotations

import numpy as np

DEPTH = 8
"""Earlier steps the NMPC's first step combines (the C twin reads it, and DAMPING, from its generated declaration)."""
DAMPING = 1.0
"""The share of the residual its steps take: undamped (fewer QPs than half; docs/design.md)."""

RESTART_GROWTH = 2.0
"""How much a residual may grow over the smallest one kept before the history is dropped."""


class AndersonMixing:
    """The next iterate of ``z = g(z)`` from the recent iterates and their residuals ``g(z) - z``.

    Parameters
    ----------
    depth : int
        How many earlier steps the combination uses.
    damping : float
        The share of the residual a step takes (1: the plain iteration's step).

    """

    def __init__(self, depth: int = DEPTH, damping: float = DAMPING) -> None:
        if depth < 0 or not 0.0 < damping <= 1.0:
            raise ValueError(f"depth = {depth} must be >= 0 and damping = {damping} in (0, 1]")
        self.depth = depth
        self.damping = damping
        self._iterates: list[np.ndarray] = []
        self._residuals: list[np.ndarray] = []

    def next(self, iterate: np.ndarray, image: np.ndarray) -> np.ndarray:
        """The next point to evaluate ``g`` at, given ``g(iterate) = image`` (flat arrays).

        A residual more than :data:`RESTART_GROWTH` times the smallest one kept drops the history
        (a restart from a damped step): the combination has stopped describing the map there.
        """
        residual = image - iterate
        if self._residuals and np.linalg.norm(residual) > RESTART_GROWTH * min(map(np.linalg.norm, self._residuals)):
            self._iterates, self._residuals = [], []
        self._iterates = [*self._iterates, iterate][-(self.depth + 1) :]
        self._residuals = [*self._residuals, residual][-(self.depth + 1) :]
        step = iterate + self.damping * residual
        if len(self._residuals) < 2:
            return step
        iterate_changes = np.diff(np.array(self._iterates), axis=0).T
        residual_changes = np.diff(np.array(self._residuals), axis=0).T
        # The combination of the last steps whose residuals cancel this one's best (least squares).
        weights = np.linalg.lstsq(residual_changes, residual, rcond=1e-12)[0]
        return step - (iterate_changes + self.damping * residual_changes) @ weights
