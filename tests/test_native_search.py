"""The loop-delay search and Anderson mixing in C give the Python controller's numbers on its own data.

The data are recorded from closed loops of the Python NMPC: the delay search's memory before
each of its calls (Jacobi order with a late sensor, so that the delay found moves; legs with
differenced rates, so that the rate changes count), and the iterates and images of a first
step's converging iteration.
"""

from __future__ import annotations

import copy
from pathlib import Path

import numpy as np
import pytest
from conftest import nmpc_closed_loop

from stewart_fmu.control import rti
from stewart_fmu.control.anderson import AndersonMixing
from stewart_fmu.control.loop_delay import LoopDelaySearch
from stewart_fmu.control.nmpc import Nmpc
from stewart_fmu.control.nmpc_functions import NmpcFunctions
from stewart_fmu.control.nmpc_settings import NmpcSettings
from stewart_fmu.native.nmpc_rti import NativeRti
from stewart_fmu.native.nmpc_search import NativeAnderson, NativeDelaySearch

DELAY_FIELDS = ("delay_found", "delay_candidate", "delay_count", "delay_confirmed")
ARRAY_FIELDS = ("hypothesis_disturbances", "hypothesis_scores", "hypothesis_rate_changes", "hypothesis_predictions")


def _recorded_search(controller: Nmpc, **loop: object) -> list[tuple[str, object, tuple]]:
    """Every learn and predict call of the controller's delay search: its name, the memory before, its arguments."""
    calls = []
    search = controller._delay_search
    learn, predict = search.learn, search.predict

    def recording_learn(memory, *args):  # noqa: ANN001, ANN202 - LoopDelaySearch's own
        calls.append(("learn", copy.deepcopy(memory), args))
        return learn(memory, *args)

    def recording_predict(memory, *args):  # noqa: ANN001, ANN202
        calls.append(("predict", copy.deepcopy(memory), args))
        return predict(memory, *args)

    search.learn, search.predict = recording_learn, recording_predict
    nmpc_closed_loop(controller, "eight", 150, prepare_next=True, **loop)
    return calls


@pytest.mark.parametrize(
    ("settings", "loop"),
    [
        (NmpcSettings(), {"jacobi": True, "sensor_delay": 1}),
        (NmpcSettings(legs_only=True, leg_rates_from_lengths=True), {"jacobi": True}),
    ],
    ids=["state", "differenced-rates"],
)
def test_the_delay_search_is_the_pythons_on_every_call(
    native_nmpc_library: Path, nmpc_functions: NmpcFunctions, settings: NmpcSettings, loop: dict
) -> None:
    controller = Nmpc(settings, functions=nmpc_functions)
    calls = _recorded_search(controller, **loop)
    python = LoopDelaySearch(nmpc_functions.interval.map(6), controller._delay_search.differenced)
    native = NativeDelaySearch(NativeRti(native_nmpc_library, controller.problem), controller._delay_search.differenced)
    changes = 0
    for name, memory, args in calls:
        expected, got = copy.deepcopy(memory), copy.deepcopy(memory)
        if name == "learn":
            changed = python.learn(expected, *args)
            assert native.learn(got, *args) == changed
            changes += changed
        else:
            python.predict(expected, *args)
            native.predict(got)
        for field in DELAY_FIELDS:
            assert int(getattr(got, field)) == int(getattr(expected, field)), field
        for field in ARRAY_FIELDS:
            want, have = getattr(expected, field), getattr(got, field)
            if want is None:
                continue
            np.testing.assert_allclose(have, want, rtol=1e-12, atol=1e-12, err_msg=field)
    assert sum(name == "learn" for name, _, _ in calls) >= 100
    if loop.get("sensor_delay"):
        assert changes >= 1  # the delay found moved, in both


def test_anderson_mixing_is_the_pythons_on_a_first_step(
    native_nmpc_library: Path, nmpc_functions: NmpcFunctions
) -> None:
    """The iterates and images of a first step from rest, mixed by both, step by step (restarts included)."""
    pairs = []
    original = rti.AndersonMixing

    class Recording(AndersonMixing):
        def next(self, iterate: np.ndarray, image: np.ndarray) -> np.ndarray:
            pairs.append((iterate.copy(), image.copy()))
            return super().next(iterate, image)

    rti.AndersonMixing = Recording
    try:
        controller = Nmpc(NmpcSettings(), functions=nmpc_functions)
        nmpc_closed_loop(controller, "circle", 1)
    finally:
        rti.AndersonMixing = original
    assert len(pairs) >= 10
    python = AndersonMixing()
    native = NativeAnderson(NativeRti(native_nmpc_library, controller.problem), pairs[0][0].size)
    for iterate, image in pairs:
        expected = python.next(iterate, image)
        np.testing.assert_allclose(native.next(iterate, image), expected, rtol=0, atol=1e-9 * np.abs(expected).max())


def test_anderson_mixing_restarts_where_the_python_restarts(
    native_nmpc_library: Path, nmpc_functions: NmpcFunctions
) -> None:
    """Residuals that grow past twice the smallest kept (restart) and just short of it (no restart)."""
    rng = np.random.default_rng(11)
    size = 40
    norms = [1.0, 0.8, 1.7, 1.9, 1.5, 3.1, 1.0, 1.99, 0.7, 1.41, 0.6, 1.3]  # restarts at 1.7 (> 1.6) and 3.1 (> 3.0)
    python = AndersonMixing()
    native = NativeAnderson(
        NativeRti(native_nmpc_library, Nmpc(NmpcSettings(), functions=nmpc_functions).problem), size
    )
    for norm in norms:
        iterate, direction = rng.normal(size=size), rng.normal(size=size)
        image = iterate + norm * direction / np.linalg.norm(direction)
        expected = python.next(iterate, image)
        np.testing.assert_allclose(native.next(iterate, image), expected, rtol=0, atol=1e-9 * np.abs(expected).max())
