"""What the NMPC remembers from one step to the next, in one place.

A cold start is a fresh :class:`NmpcMemory`; :meth:`NmpcMemory.snapshot` and
:meth:`NmpcMemory.restore` (the FMU state) come from its fields, so a field added here is
saved and restored without another list to keep.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from stewart_fmu.control.intervals import ShootingIntervals
from stewart_fmu.errors import ParameterError


def _plain(array: np.ndarray | None) -> list | None:
    """An array as nested lists (a snapshot's plain data), None kept."""
    return None if array is None else array.tolist()


def _array(data: list | None) -> np.ndarray | None:
    """The array of :func:`_plain`'s lists, None kept."""
    return None if data is None else np.asarray(data, dtype=float)


@dataclass
class NmpcMemory:
    """The controller's state between steps (SI units; None where there is nothing yet)."""

    plan: np.ndarray | None = None
    """The solved forces (N, 6), the next step's starting guess (N)."""
    states: np.ndarray | None = None
    """The states (N + 1, 12) the plan predicts, from the measured one."""
    previous_force: np.ndarray | None = None
    """The force applied at the last step (N)."""
    previous_rate_ref: np.ndarray | None = None
    """The reference rate at the last step (its change gives the preview's acceleration)."""
    previous_acceleration_ref: np.ndarray | None = None
    """The reference acceleration at the last step (its change gives the preview's jerk)."""
    predicted_state: np.ndarray | None = None
    """The state the last step predicted for this measurement (the bias of eqs. 13-14 is the
    measured pose minus its pose; the disturbance estimate learns from the whole error)."""
    predicted_sensitivity: np.ndarray | None = None
    """That prediction's derivative in the forces (12x6), to read its error as a leg force ..."""
    predicted_inverse: np.ndarray | None = None
    """... and its pseudo-inverse (6x12), made in the preparation."""
    bias: np.ndarray = field(default_factory=lambda: np.zeros(6))
    """The bias added to every predicted pose (m, rad)."""
    disturbance: np.ndarray = field(default_factory=lambda: np.zeros(6))
    """The estimated leg-force disturbance, added to the forces in every prediction (N)."""
    committed: np.ndarray = field(default_factory=lambda: np.zeros((0, 6)))
    """The forces given out but not yet in effect, oldest first (input_delay x 6, N); a host's
    start values of the force outputs, zero, before the first steps."""
    terminal_weight: np.ndarray | None = None
    """The terminal weight ``P`` (12x12), solved once per run."""
    model_a: np.ndarray | None = None
    """The intervals' transition matrices ``A`` (N, 12, 12) ..."""
    model_b: np.ndarray | None = None
    """... and ``B`` (N, 12, 6)."""
    cursor: np.ndarray = field(default_factory=lambda: np.array(0))
    """The interval last relinearised in turn (1 .. N-1)."""
    next: ShootingIntervals | None = None
    """The next step's intervals, prepared; they go with the models, which the preparation has
    already shifted, and are dropped only together with them."""

    def forget_models(self) -> None:
        """Drop the intervals' transition matrices and the preparation (all are linearised at the next step)."""
        self.model_a = self.model_b = None
        self.cursor = np.array(0)
        self.next = None

    def snapshot(self) -> dict[str, Any]:
        """Every field as plain data (lists, None), the prepared intervals as a dict of their fields."""
        state: dict[str, Any] = {}
        for spec in dataclasses.fields(self):
            value = getattr(self, spec.name)
            if spec.name == "next":
                state[spec.name] = None if value is None else {k: _plain(v) for k, v in vars(value).items()}
            else:
                state[spec.name] = _plain(value)
        return state

    @classmethod
    def from_snapshot(cls, snapshot: dict[str, Any], horizon: int) -> NmpcMemory:
        """The memory of a :meth:`snapshot` taken with ``horizon`` intervals (ParameterError otherwise)."""
        plan = snapshot["plan"]
        if plan is not None and len(plan) != horizon:
            raise ParameterError(f"the saved NMPC state has horizon {len(plan)}, the controller {horizon}")
        values = {}
        for spec in dataclasses.fields(cls):
            data = snapshot[spec.name]
            if spec.name == "next" and data is not None:
                values[spec.name] = ShootingIntervals(**{k: _array(v) for k, v in data.items()})
            else:
                values[spec.name] = _array(data)
        values["committed"] = values["committed"].reshape(-1, 6)  # (an empty list has lost its columns)
        return cls(**values)
