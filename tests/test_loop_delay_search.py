"""The loop-delay search's decisions, on one-step errors made up per hypothesis."""

from __future__ import annotations

import casadi as ca
import numpy as np

from stewart_fmu.control.loop_delay import CONFIRMED_STEPS, DWELL_STEPS, HYPOTHESES, LoopDelaySearch
from stewart_fmu.control.nmpc_memory import NmpcMemory

SAMPLE = 0.01


def _search() -> tuple[LoopDelaySearch, NmpcMemory]:
    x, u, p, h = ca.SX.sym("x", 12), ca.SX.sym("u", 6), ca.SX.sym("p", 1), ca.SX.sym("h")
    never_called = ca.Function("interval", [x, u, p, h], [x]).map(HYPOTHESES)  # learn() predicts nothing
    search, memory = LoopDelaySearch(never_called), NmpcMemory()
    search.start(memory, 0)
    memory.predicted_inverse = np.hstack([np.eye(6), np.zeros((6, 6))])  # an error in a pose reads as that force
    return search, memory


def _feed(search: LoopDelaySearch, memory: NmpcMemory, errors: np.ndarray, steps: int) -> list[int]:
    """``steps`` measurements where hypothesis d errs by ``errors[d]`` (N, every leg); the delays found."""
    found = []
    for _ in range(steps):
        measured = np.zeros(12)
        memory.hypothesis_predictions = np.zeros((HYPOTHESES, 12))
        memory.hypothesis_predictions[:, :6] = -errors[:, None]
        memory.hypothesis_disturbances = np.zeros((HYPOTHESES, 6))  # no estimate carried: the error as given
        search.learn(memory, measured, force_limit=100.0, sample_time=SAMPLE)
        found.append(int(memory.delay_found))
    return found


def test_a_clearly_better_delay_is_taken_after_its_dwell() -> None:
    search, memory = _search()
    errors = np.full(HYPOTHESES, 1.0)
    errors[2] = 0.1
    found = _feed(search, memory, errors, 40)
    first = found.index(2)
    assert DWELL_STEPS - 1 <= first <= 10 and set(found[first:]) == {2}


def test_a_confirmed_delay_is_kept_when_another_fits_better_later() -> None:
    # A model error that passes for a delay (a heavier platform answers later) made the next larger
    # delay fit better for over a second late in a run; followed, it lost the platform.
    search, memory = _search()
    errors = np.full(HYPOTHESES, 1.0)
    errors[2] = 0.1
    _feed(search, memory, errors, 10 + CONFIRMED_STEPS)  # found, then the clear best for long enough
    later = np.full(HYPOTHESES, 1.0)
    later[3] = 0.05
    assert set(_feed(search, memory, later, 300)) == {2}


def test_an_unconfirmed_delay_still_gives_way() -> None:
    search, memory = _search()
    errors = np.full(HYPOTHESES, 1.0)
    errors[2] = 0.1
    _feed(search, memory, errors, 10)  # found, but not yet confirmed
    assert int(memory.delay_confirmed) < CONFIRMED_STEPS
    later = np.full(HYPOTHESES, 1.0)
    later[3] = 0.05
    assert _feed(search, memory, later, 60)[-1] == 3


def test_a_reset_starts_the_search_again() -> None:
    search, memory = _search()
    errors = np.full(HYPOTHESES, 1.0)
    errors[2] = 0.1
    _feed(search, memory, errors, 10 + CONFIRMED_STEPS)
    search.start(memory, 0)
    later = np.full(HYPOTHESES, 1.0)
    later[3] = 0.05
    assert _feed(search, memory, later, 40)[-1] == 3
