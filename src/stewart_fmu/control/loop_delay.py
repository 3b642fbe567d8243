"""The delay of the NMPC's loop, found from its own data: which delay's predictions come true.

The loop delay ``d`` is the number of samples from a measurement's instant to when the forces
computed from it take effect: the actuation delay (one sample when the host steps in Jacobi
order) plus the measurement's (a sensor's delay line; in Jacobi order every FMU between plant
and controller adds one). Under delay ``d`` the measurement ``y_{k+1}`` follows ``y_k`` under the
force given out ``d`` samples before ``y_k``'s: ``y_{k+1} = f(y_k, u_{k-d} + disturbance)``.

Each hypothesis ``d = 0 .. MAX_LOOP_DELAY`` predicts the next measurement that way, with a
leg-force disturbance estimate of its own (the one-step error read as a force through the
prediction's ``B``, taken in whole): a hypothesis that shared the controller's estimate would
look right whenever that estimate had absorbed the delay's error, which it does for any force
that changes linearly in time. With its own, a hypothesis's error is the change of the force
change between the samples it confuses, and zero for the true delay (up to the model error,
which all share). The errors, as forces, are weighed over a short exponential window; the delay
found changes to the best hypothesis only when its score has been below ``SWITCH_RATIO`` of the
current one's for ``DWELL_STEPS`` steps in a row: under sensor noise, which every hypothesis
sees alike, the scores stay close and nothing switches.

A delay found is kept for the rest of the run once it has been the clear best (its score below
``SWITCH_RATIO`` of every other's) on ``CONFIRMED_STEPS`` steps: a loop's delay is the host's
step order and the sensors', which do not change within a run, while a model error can pass for
one. A heavier platform answers later, as if the forces came later, and in the study's combined
case (30 % more mass, encoder noise) the next larger delay fit better for more than a second
late in the run; followed, it lost the platform. From then on the NMPC neither predicts nor
scores the hypotheses. A reset starts the search again.

While the forces do not change (holding still) every hypothesis predicts the same and the
delay found stays; the platform's first motion tells them apart within a few samples.

Leg rates computed as differences of the lengths (``leg_rates_from_lengths``) are the mean rate
over the last sample, half a sample late: started from them, every hypothesis would carry the
same large error, hiding their differences. With ``differenced`` each hypothesis starts from
the measured rate plus half the rate change it predicted over the last sample, and predicts
the next measurement as the mean rate over the next one, as the sensor measures it.
"""

from __future__ import annotations

import numpy as np

from stewart_fmu.control.buffered import BufferedFunction
from stewart_fmu.control.nmpc_memory import NmpcMemory

MAX_LOOP_DELAY = 5
"""Largest loop delay looked for (samples): Jacobi order with two samples of sensor delay
behind a Sensors FMU is 4."""
WINDOW_S = 0.05
"""Time constant of the scores' exponential window (s)."""
SWITCH_RATIO = 0.3
"""A hypothesis replaces the delay found when its score is below this share of the found one's ..."""
DWELL_STEPS = 5
"""... for this many steps in a row."""
CONFIRMED_STEPS = 50
"""Steps on which the delay found must be the clear best before it is kept for the run."""
HYPOTHESES = MAX_LOOP_DELAY + 1


def search_settled(memory: NmpcMemory) -> bool:
    """Whether the delay found is kept for the rest of the run: its hypotheses need no more predictions."""
    return memory.delay_confirmed is not None and int(memory.delay_confirmed) >= CONFIRMED_STEPS


class LoopDelaySearch:
    """The hypotheses' one-step predictions, scores and the delay found, kept in an :class:`NmpcMemory`.

    Parameters
    ----------
    interval_map : casadi.Function
        ``(x, u, m, h) -> x_next`` mapped over :data:`HYPOTHESES` columns (one RK4 interval each).

    differenced : bool
        Whether the measured rates are differences of the measured poses (see the module).

    """

    def __init__(self, interval_map: object, differenced: bool = False) -> None:
        self._intervals = BufferedFunction(interval_map)
        self.differenced = differenced

    def measured_sensitivity(self, sensitivity: np.ndarray) -> np.ndarray:
        """The sensitivity ``B`` (12x6) of what the sensor measures next to the force over the sample.

        A differenced rate is the mean over the sample: half the end rate's sensitivity.
        """
        if not self.differenced:
            return sensitivity
        return np.vstack([sensitivity[:6], 0.5 * sensitivity[6:]])

    @staticmethod
    def start(memory: NmpcMemory, delay: int) -> None:
        """Begin a run's search at ``delay`` (the one the first step assumes)."""
        memory.delay_found = np.array(delay)
        memory.delay_candidate = np.array(-1)
        memory.delay_count = np.array(0)
        memory.delay_confirmed = np.array(0)
        memory.hypothesis_disturbances = np.zeros((HYPOTHESES, 6))
        memory.hypothesis_scores = np.zeros(HYPOTHESES)
        memory.hypothesis_predictions = None
        memory.hypothesis_rate_changes = np.zeros((HYPOTHESES, 6))

    def learn(self, memory: NmpcMemory, measured: np.ndarray, force_limit: float, sample_time: float) -> bool:
        """Score every hypothesis on this measurement; whether the delay found changed.

        Parameters
        ----------
        memory : NmpcMemory
            Holds the hypotheses' predictions of this measurement and the prediction's
            pseudo-inverse ``B^+`` (the preparation's).
        measured : numpy.ndarray
            The measured state (12).
        force_limit : float
            Largest disturbance estimate kept (N).
        sample_time : float
            The sample time (s).

        """
        predictions, inverse = memory.hypothesis_predictions, memory.predicted_inverse
        if predictions is None or inverse is None:
            return False
        as_force = (measured[None, :] - predictions) @ inverse.T  # (hypotheses, 6), N
        memory.hypothesis_disturbances = np.clip(memory.hypothesis_disturbances + as_force, -force_limit, force_limit)
        weight = np.exp(-sample_time / WINDOW_S)
        memory.hypothesis_scores = weight * memory.hypothesis_scores + (1 - weight) * np.sum(as_force**2, axis=1)
        scores, found = memory.hypothesis_scores, int(memory.delay_found)
        confirmed = int(memory.delay_confirmed)
        if confirmed >= CONFIRMED_STEPS:
            return False  # kept for the run (the NMPC stops predicting for the hypotheses then)
        best = int(np.argmin(scores))
        if best == found and scores[found] < SWITCH_RATIO * np.partition(scores, 1)[1]:
            memory.delay_confirmed = np.array(confirmed + 1)
        if best == found or not scores[best] < SWITCH_RATIO * scores[found]:
            memory.delay_candidate, memory.delay_count = np.array(-1), np.array(0)
            return False
        count = int(memory.delay_count) + 1 if int(memory.delay_candidate) == best else 1
        memory.delay_candidate, memory.delay_count = np.array(best), np.array(count)
        if count < DWELL_STEPS:
            return False
        memory.delay_found = np.array(best)
        memory.delay_confirmed = np.array(0)
        memory.delay_candidate, memory.delay_count = np.array(-1), np.array(0)
        return True

    def predict(self, memory: NmpcMemory, model: np.ndarray, sample_time: float) -> None:
        """Each hypothesis's prediction of the next measurement, from this one and the forces given out.

        ``memory.forces_out`` holds at least :data:`HYPOTHESES` forces, oldest first; ``model`` is
        the model vector (:attr:`~stewart_fmu.control.nmpc_problem.NmpcProblem.model_vector`).
        """
        if memory.measured is None or memory.forces_out is None or memory.hypothesis_disturbances is None:
            return
        intervals = self._intervals
        start = np.repeat(memory.measured[None, :], HYPOTHESES, axis=0)  # (hypotheses, 12)
        changes = memory.hypothesis_rate_changes
        if self.differenced and changes is not None:
            start[:, 6:] += 0.5 * changes  # the rate now, from the mean over the last sample
        intervals.inputs[0][:] = start.T
        # Hypothesis d: the force given out d samples before the newest acts over the next sample.
        newest_first = memory.forces_out[::-1][:HYPOTHESES]
        intervals.inputs[1][:] = (newest_first + memory.hypothesis_disturbances).T
        intervals.inputs[2][:] = model[:, None]
        intervals.inputs[3][:] = sample_time
        intervals()
        predicted = intervals.outputs[0].T.copy()
        if self.differenced:
            memory.hypothesis_rate_changes = predicted[:, 6:] - start[:, 6:]
            predicted[:, 6:] = 0.5 * (predicted[:, 6:] + start[:, 6:])  # the mean rate the sensor will give
        memory.hypothesis_predictions = predicted
