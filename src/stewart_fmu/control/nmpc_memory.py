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
    measured: np.ndarray | None = None
    """The state measured at the last step (from the leg lengths with ``legs_only``)."""
    predicted_state: np.ndarray | None = None
    """The state the last step predicted for this measurement: the Kalman filter's prior (the bias
    of eqs. 13-14 is the measured pose minus its pose)."""
    predicted_transition: np.ndarray | None = None
    """That prediction's derivatives in the state (12x12) ..."""
    predicted_sensitivity: np.ndarray | None = None
    """... and in the forces (12x6, also to read a prediction error as a leg force) ..."""
    predicted_inverse: np.ndarray | None = None
    """... and the latter's pseudo-inverse (6x12), made in the preparation."""
    predicted_from: np.ndarray | None = None
    """A delayed loop's prediction's start: state, force and disturbance (24), kept until the
    preparation makes its derivatives (the feedback integrates the end state alone)."""
    bias: np.ndarray = field(default_factory=lambda: np.zeros(6))
    """The bias added to every predicted pose (m, rad)."""
    disturbance: np.ndarray = field(default_factory=lambda: np.zeros(6))
    """The leg-force disturbance the prediction adds to the forces, from the first predicted
    interval on (N)."""
    estimate: np.ndarray | None = None
    """The Kalman filter's estimate at the last measurement's instant (24): the state (12), the
    leg-force disturbance (6, N) and its rate (6, N/s)."""
    covariance: np.ndarray | None = None
    """The covariance of the estimate after the next measurement (24x24), made in the preparation ..."""
    gain: np.ndarray | None = None
    """... with the gain (24x12) that the next measurement's innovation is taken in with."""
    forces_out: np.ndarray | None = None
    """The last forces given out, oldest first ((MAX_LOOP_DELAY + 1) x 6, N); zero, a host's start
    values of the force outputs, before the first steps."""
    loop_delay: np.ndarray = field(default_factory=lambda: np.array(-1))
    """The loop delay predicted with (samples; -1 before the first step)."""
    reference_lag: np.ndarray = field(default_factory=lambda: np.array(-1))
    """Samples by which the reference is late (1 when it is the one set in initialization at the
    first step, as in Jacobi order; -1 before the first step)."""
    initial_reference: np.ndarray | None = None
    """The reference set before the first step (in initialization), 12."""
    delay_found: np.ndarray = field(default_factory=lambda: np.array(-1))
    """The loop delay whose one-step predictions fit the data best, held with hysteresis (samples)."""
    delay_candidate: np.ndarray = field(default_factory=lambda: np.array(-1))
    """A delay that has fit better than the one found, and for how many steps in a row ..."""
    delay_count: np.ndarray = field(default_factory=lambda: np.array(0))
    """... (a switch needs :data:`~stewart_fmu.control.loop_delay.DWELL_STEPS`)."""
    delay_confirmed: np.ndarray = field(default_factory=lambda: np.array(0))
    """Steps on which the delay found was the clear best; at
    :data:`~stewart_fmu.control.loop_delay.CONFIRMED_STEPS` it is kept for the run."""
    hypothesis_disturbances: np.ndarray | None = None
    """Each delay hypothesis's own leg-force disturbance estimate ((MAX_LOOP_DELAY + 1) x 6, N) ..."""
    hypothesis_predictions: np.ndarray | None = None
    """... its prediction of the next measurement ((MAX_LOOP_DELAY + 1) x 12), made in the preparation ..."""
    hypothesis_scores: np.ndarray | None = None
    """... its exponentially weighted mean squared one-step error, as a leg force (N^2) ..."""
    hypothesis_rate_changes: np.ndarray | None = None
    """... and the rate change it predicted over the last sample ((MAX_LOOP_DELAY + 1) x 6; differenced rates)."""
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
        return cls(**values)
