"""The NMPC's optimal control problem (the paper's eqs. 15-17), declared once, as data.

Stage ``j = 0 .. N-1`` of the horizon holds the state ``x_j`` at node ``j`` (12: pose and
rates; ``x_0`` is measured), the force ``u_j`` held over interval ``j`` (6) and the force
before it, ``u_{j-1}`` (6; at stage 0 the force applied last, when there is one). What the
problem weighs or bounds is a :class:`StageMap`, linear in these,
``y_j = C_x x_j + C_u u_j + C_v u_{j-1}``, or the leg lengths at a node (a QP linearises them).

**Cost** (eq. 15): a sum of :class:`CostTerm` ``||y_j - y_ref,j||^2_W`` over the stages, plus
the terminal weight ``||x_N - x_ref,N||^2_P`` (solved at run time) and ``||s||^2_T`` on the soft
bounds' slacks. A term of the state counts at nodes ``1..N-1`` (node 0 is measured, node N
has ``P``), a term of the forces over intervals ``0..N-1``; one of ``u_{j-1}`` is left out at
stage 0 when there is no previous force (the first change is free). A term that ``tracks``
has the reference as its target: its map applied to the reference state (the pose less the
bias of eqs. 13-14) and to the forces ``u_s`` that hold it; any other's target is zero.

**Constraints** (eqs. 16-17): :class:`Bound`, a range on a map at every node ``1..N`` (for a
map of the state; it sees the pose with the bias) or interval ``0..N-1`` (of the forces), or
on the leg lengths at the nodes. A hard bound must hold; a soft one is widened by a slack
``s >= 0`` of its own, weighted by T in the cost.

The solvers read this declaration: the Riccati recursion's stage functions (:mod:`lq_steps`),
the condensed QP (:mod:`condensing`) and the IPOPT baseline's ``Opti``
(:mod:`nmpc_baseline`). A number in a declaration is either a value or the name of a field
of :class:`NmpcSettings` (or, for bounds, of :class:`PlatformParameters`), resolved by
:class:`NmpcProblem`.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import casadi as ca
import numpy as np

from stewart_fmu.control.nmpc_settings import NmpcSettings
from stewart_fmu.model.dynamics import model_vector
from stewart_fmu.model.parameters import PlatformParameters
from stewart_fmu.names import POSE_NAMES

STATE_SIZE = 12
"""``x = [q; q']``: pose (m, rad) and rates (m/s, rad/s)."""
FORCE_SIZE = 6
"""``u``: the six leg forces (N)."""

Matrix = tuple[tuple[float, ...], ...]
Number = str | float
"""A value, or the name of a setting (or platform parameter) that holds it."""


def _matrix(array: np.ndarray) -> Matrix:
    return tuple(tuple(float(v) for v in row) for row in np.asarray(array, dtype=float))


@dataclass(frozen=True)
class StageMap:
    """``y = C_x x_j + C_u u_j + C_v u_{j-1}``: a linear quantity of one stage (rows: its entries).

    Either of the state (``C_x`` only) or of the forces (``C_u``, ``C_v``); build one with
    :meth:`of_state` or :meth:`of_forces`.
    """

    name: str
    state: Matrix
    force: Matrix
    previous: Matrix

    def __post_init__(self) -> None:
        sizes = {len(self.state), len(self.force), len(self.previous)}
        if len(sizes) != 1 or not self.size:
            raise ValueError(f"map {self.name!r}: C_x, C_u and C_v need the same number (>= 1) of rows")
        if self.on_state and (self.on_forces or self.on_previous):
            raise ValueError(f"map {self.name!r} is of the state or of the forces, not of both")

    @classmethod
    def of_state(cls, name: str, rows: np.ndarray) -> StageMap:
        """A map ``y = C_x x`` of the state at a node (``rows``: ``C_x``, m x 12)."""
        c_x = np.atleast_2d(np.asarray(rows, dtype=float))
        zero = np.zeros((c_x.shape[0], FORCE_SIZE))
        return cls(name, _matrix(c_x), _matrix(zero), _matrix(zero))

    @classmethod
    def of_forces(cls, name: str, force: np.ndarray, previous: np.ndarray | None = None) -> StageMap:
        """A map ``y = C_u u_j + C_v u_{j-1}`` of an interval's forces (m x 6 each)."""
        c_u = np.atleast_2d(np.asarray(force, dtype=float))
        c_v = np.zeros_like(c_u) if previous is None else np.atleast_2d(np.asarray(previous, dtype=float))
        return cls(name, _matrix(np.zeros((c_u.shape[0], STATE_SIZE))), _matrix(c_u), _matrix(c_v))

    @property
    def size(self) -> int:
        """Number of rows ``m``."""
        return len(self.state)

    @functools.cached_property
    def c_x(self) -> np.ndarray:
        """``C_x`` (m x 12)."""
        return np.array(self.state, dtype=float).reshape(self.size, STATE_SIZE)

    @functools.cached_property
    def c_u(self) -> np.ndarray:
        """``C_u`` (m x 6)."""
        return np.array(self.force, dtype=float).reshape(self.size, FORCE_SIZE)

    @functools.cached_property
    def c_v(self) -> np.ndarray:
        """``C_v`` (m x 6), on the force before."""
        return np.array(self.previous, dtype=float).reshape(self.size, FORCE_SIZE)

    @property
    def on_state(self) -> bool:
        """Whether it is a quantity of the state (at the nodes)."""
        return bool(np.any(self.c_x))

    @property
    def on_forces(self) -> bool:
        """Whether it weighs the interval's own force."""
        return bool(np.any(self.c_u))

    @property
    def on_previous(self) -> bool:
        """Whether it involves the force before (so is free at stage 0 without one)."""
        return bool(np.any(self.c_v))

    def stacked(self, horizon: int) -> tuple[np.ndarray, np.ndarray]:
        """Over the intervals, as ``Y = E U + E_0 u_prev`` in the stacked forces ``U`` (6N).

        Returns ``E`` (N m x 6N) and ``E_0`` (N m x 6), which only stage 0's rows have.
        """
        m = self.size
        e = np.zeros((horizon * m, FORCE_SIZE * horizon))
        for j in range(horizon):
            e[j * m : (j + 1) * m, FORCE_SIZE * j : FORCE_SIZE * (j + 1)] = self.c_u
            if j:
                e[j * m : (j + 1) * m, FORCE_SIZE * (j - 1) : FORCE_SIZE * j] = self.c_v
        first = np.zeros((horizon * m, FORCE_SIZE))
        first[:m] = self.c_v
        return e, first


def _rows(count: int, start: int, width: int) -> np.ndarray:
    return np.eye(width)[start : start + count]


POSE = StageMap.of_state("pose", _rows(6, 0, STATE_SIZE))
"""The pose ``q`` at a node (m, rad)."""
FORCES = StageMap.of_forces("forces", np.eye(FORCE_SIZE))
"""The interval's forces ``u_j`` (N)."""
FORCE_CHANGES = StageMap.of_forces("force changes", np.eye(FORCE_SIZE), -np.eye(FORCE_SIZE))
"""The change ``u_j - u_{j-1}`` from one interval to the next (N)."""


@dataclass(frozen=True)
class CostTerm:
    """``||y_j - y_ref,j||^2_W`` summed over the stages, ``W`` diagonal.

    Attributes
    ----------
    name : str
        What it weighs, for messages.
    quantity : StageMap
        ``y``.
    weight : tuple
        ``W``'s diagonal, one per row (1 / unit^2): numbers or :class:`NmpcSettings` fields.
    tracks : bool
        The target is the reference (the map of the reference state and of ``u_s``); else zero.

    """

    name: str
    quantity: StageMap
    weight: tuple[Number, ...]
    tracks: bool

    def __post_init__(self) -> None:
        if len(self.weight) != self.quantity.size:
            raise ValueError(f"cost term {self.name!r}: {len(self.weight)} weights for {self.quantity.size} rows")
        if self.tracks and self.quantity.on_previous:
            raise ValueError(f"cost term {self.name!r}: a term of the previous force cannot track the reference")


@dataclass(frozen=True)
class Bound:
    """``lower <= y <= upper`` at every stage of ``quantity`` (None: the leg lengths, m), hard or soft.

    Attributes
    ----------
    name : str
        What it bounds, for messages.
    quantity : StageMap or None
        ``y``; None for the six leg lengths at the nodes.
    lower, upper : tuple
        The range per row: numbers, or :class:`NmpcSettings` or :class:`PlatformParameters` fields.
    slack_weight : tuple, optional
        For a soft bound, T on its slack's rows (1 / unit^2); None for a hard one.

    """

    name: str
    quantity: StageMap | None
    lower: tuple[Number, ...]
    upper: tuple[Number, ...]
    slack_weight: tuple[Number, ...] | None = None

    def __post_init__(self) -> None:
        rows = FORCE_SIZE if self.quantity is None else self.quantity.size
        given = [self.lower, self.upper, *(() if self.slack_weight is None else (self.slack_weight,))]
        if any(len(values) != rows for values in given):
            raise ValueError(f"bound {self.name!r}: every range and weight needs {rows} entries")

    @property
    def soft(self) -> bool:
        """Whether a slack may widen it."""
        return self.slack_weight is not None

    @property
    def size(self) -> int:
        """Rows per stage."""
        return FORCE_SIZE if self.quantity is None else self.quantity.size

    @property
    def on_nodes(self) -> bool:
        """Whether it holds at the nodes 1..N (a quantity of the state), else over the intervals."""
        return self.quantity is None or self.quantity.on_state


COST_TERMS: tuple[CostTerm, ...] = (
    CostTerm("pose tracking", POSE, tuple(f"Q_{name}" for name in POSE_NAMES), tracks=True),
    CostTerm("forces from u_s", FORCES, tuple(f"R_{i}" for i in range(1, 7)), tracks=True),
    CostTerm("force changes", FORCE_CHANGES, tuple(f"S_{i}" for i in range(1, 7)), tracks=False),
)
"""Eq. 15: Q on the pose error, R on ``u - u_s``, S on the force change (the order they are summed in)."""

BOUNDS: tuple[Bound, ...] = (
    Bound("force", FORCES, ("F_min",) * 6, ("F_max",) * 6),
    Bound("force change", FORCE_CHANGES, ("-dF_max",) * 6, ("dF_max",) * 6),
    Bound(
        "workspace",
        POSE,
        tuple(f"{name}_min" for name in POSE_NAMES),
        tuple(f"{name}_max" for name in POSE_NAMES),
        ("T_pose",) * 6,
    ),
    Bound("leg stroke", None, ("L_min",) * 6, ("L_max",) * 6, ("T_leg",) * 6),
)
"""Eqs. 16-17: hard bounds on the forces and their change, soft ones on the pose and the leg stroke."""


@dataclass(frozen=True)
class NmpcProblem:
    """What the NMPC solves: the declaration, with the numbers of its settings and model parameters.

    Parameters
    ----------
    settings : NmpcSettings
        Weights, bounds, horizon.
    params : PlatformParameters
        The prediction model's parameters.
    cost_terms, bounds : tuple
        The declaration (:data:`COST_TERMS`, :data:`BOUNDS` by default).

    """

    settings: NmpcSettings
    params: PlatformParameters
    cost_terms: tuple[CostTerm, ...] = COST_TERMS
    bounds: tuple[Bound, ...] = BOUNDS

    @functools.cached_property
    def p(self) -> np.ndarray:
        """The prediction model's parameter vector."""
        return self.params.to_vector()

    @functools.cached_property
    def model_vector(self) -> np.ndarray:
        """What the NMPC's functions take for the model: :attr:`p` and its geometry (``model_vector``)."""
        return np.asarray(model_vector(ca.DM(self.p))).ravel()  # (evaluated as it stands: no function built)

    @property
    def horizon(self) -> int:
        """Number of intervals N."""
        return self.settings.horizon

    def value(self, entry: Number) -> float:
        """A declared number: itself, or the setting or parameter it names (``-name``: its negative)."""
        if not isinstance(entry, str):
            return float(entry)
        sign, name = (-1.0, entry[1:]) if entry.startswith("-") else (1.0, entry)
        for source in (self.settings, self.params):
            if hasattr(source, name):
                return sign * float(getattr(source, name))
        raise ValueError(f"{name!r} is neither an NMPC setting nor a platform parameter")

    def values(self, entries: tuple[Number, ...]) -> np.ndarray:
        """Declared numbers as an array."""
        return np.array([self.value(entry) for entry in entries])

    # -- the cost ------------------------------------------------------------------------------
    @functools.cached_property
    def term_weights(self) -> tuple[np.ndarray, ...]:
        """Each cost term's diagonal weight, in the declaration's order."""
        return tuple(self.values(term.weight) for term in self.cost_terms)

    def stage_weights(self, first: bool, has_previous: bool) -> np.ndarray:
        """Every term's weights at one stage, stacked in the declaration's order.

        At stage 0 (``first``) the terms of the (measured) state are left out, and without a
        previous force the terms of it too.
        """
        parts = []
        for term, weight in zip(self.cost_terms, self.term_weights, strict=True):
            off = first and (term.quantity.on_state or (term.quantity.on_previous and not has_previous))
            parts.append(np.zeros_like(weight) if off else weight)
        return np.concatenate(parts)

    @functools.cached_property
    def state_weight(self) -> np.ndarray:
        """The state terms' weight on a whole node state (12x12; the Riccati equation's Q)."""
        return self._weight_sum(lambda q: q.on_state, lambda q: q.c_x, STATE_SIZE)

    @functools.cached_property
    def force_weight(self) -> np.ndarray:
        """The weight of the terms of the forces alone, not their change (6x6; the Riccati equation's R)."""
        return self._weight_sum(lambda q: q.on_forces and not q.on_previous, lambda q: q.c_u, FORCE_SIZE)

    def _weight_sum(self, chosen, matrix, size: int) -> np.ndarray:  # noqa: ANN001 - two small selectors
        total = np.zeros((size, size))
        for term, weight in zip(self.cost_terms, self.term_weights, strict=True):
            if chosen(term.quantity):
                c = matrix(term.quantity)
                total += c.T @ (weight[:, None] * c)
        return total

    # -- the constraints -------------------------------------------------------------------------
    def limits(self, bound: Bound) -> tuple[np.ndarray, np.ndarray]:
        """A bound's range per row (lower, upper)."""
        return self.values(bound.lower), self.values(bound.upper)

    @functools.cached_property
    def soft_bounds(self) -> tuple[Bound, ...]:
        """The soft bounds, in order: each owns the next ``size`` entries of the slack."""
        return tuple(bound for bound in self.bounds if bound.soft)

    @functools.cached_property
    def hard_bounds(self) -> tuple[Bound, ...]:
        """The hard bounds, in order."""
        return tuple(bound for bound in self.bounds if not bound.soft)

    @functools.cached_property
    def slack_weight(self) -> np.ndarray:
        """T on the slack of every soft bound, stacked in order."""
        return np.concatenate([self.values(b.slack_weight) for b in self.soft_bounds] or [np.zeros(0)])

    def hard_range(self, quantity: StageMap) -> tuple[np.ndarray, np.ndarray] | None:
        """The range of the hard bound on exactly ``quantity`` (for example :data:`FORCES`), or None."""
        bound = next((b for b in self.hard_bounds if b.quantity == quantity), None)
        return None if bound is None else self.limits(bound)

    @functools.cached_property
    def force_range(self) -> tuple[np.ndarray, np.ndarray]:
        """The hard range of every force (N): the QP's variable bounds (unbounded when none is declared)."""
        found = self.hard_range(FORCES)
        return found if found is not None else (np.full(FORCE_SIZE, -np.inf), np.full(FORCE_SIZE, np.inf))
