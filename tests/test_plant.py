"""The plant object: bad input gives clear errors and loses nothing."""

from __future__ import annotations

import numpy as np
import pytest

from stewart_fmu.errors import ParameterError, StrokeError
from stewart_fmu.model.plant import Plant
from stewart_fmu.model.platform import HOME_POSE, StewartPlatformModel


def test_nan_force_names_the_input_and_keeps_the_state(model: StewartPlatformModel) -> None:
    plant = Plant(model)
    before = plant.state.copy()
    with pytest.raises(ParameterError, match="F3 = nan is not finite"):
        plant.step([1, 1, np.nan, 1, 1, 1], 0.01)
    assert np.array_equal(plant.state, before)


@pytest.mark.parametrize("dt", [0.0, -0.01, np.inf, np.nan, 1.01, 1e300])
def test_bad_step_size_is_rejected(model: StewartPlatformModel, dt: float) -> None:
    # 1e300 once integrated forever (its RK4 pieces grow with the step): now refused at once.
    with pytest.raises(ParameterError, match="step size = .* allowed: greater than 0 and at most 1 s"):
        Plant(model).step(np.zeros(6), dt)


def test_leaving_the_stroke_names_leg_and_time_and_keeps_the_state(model: StewartPlatformModel) -> None:
    plant = Plant(model)
    with pytest.raises(StrokeError, match=r"leg \d \(L\d\) length .* outside the stroke \[0.4, 0.75\] m at t = "):
        for _ in range(300):
            last = plant.state.copy()
            plant.step(np.full(6, 20.0), 0.01)
    assert np.array_equal(plant.state, last)
    assert np.all(plant.leg_lengths <= 0.75)


def test_stroke_warning_mode_goes_on(model: StewartPlatformModel) -> None:
    warnings: list[str] = []
    plant = Plant(model, stroke_is_error=False, warn=warnings.append)
    for _ in range(40):
        plant.step(np.full(6, 20.0), 0.01)
    assert warnings and "stroke" in warnings[0]
    assert plant.leg_lengths.max() > 0.75


def test_initial_state_outside_the_stroke_is_rejected(model: StewartPlatformModel) -> None:
    with pytest.raises(StrokeError, match="in the initial state"):
        Plant(model, q0=[0, 0, 0.3, 0, 0, 0])


def test_outputs_at_start_are_the_initial_state(model: StewartPlatformModel) -> None:
    q0 = HOME_POSE + [0.01, -0.02, 0.03, 0.05, -0.04, 0.02]
    plant = Plant(model, q0=q0, qd0=[0.1, 0, 0, 0, 0, 0])
    assert np.array_equal(plant.pose, q0)
    assert np.allclose(plant.leg_lengths, model.leg_lengths(q0))
    assert np.allclose(plant.leg_rates, model.leg_jacobian(q0) @ [0.1, 0, 0, 0, 0, 0])
