"""The NMPC controller in C (``nmpc_controller.c``) steers the closed loops as the Python controller does.

Everything of the step is C here: the checks, the estimator, the delay search, the preview,
the real-time iteration, the first step solved ahead or its converging iteration. Both
controllers run the same loops from rest, and their forces and the plant's poses are compared
at every step.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest
from conftest import nmpc_closed_loop

from stewart_fmu.control.nmpc import Nmpc
from stewart_fmu.control.nmpc_functions import NmpcFunctions
from stewart_fmu.control.nmpc_settings import NmpcSettings
from stewart_fmu.errors import ParameterError
from stewart_fmu.native.nmpc_controller import NativeNmpc

FORCE_TOLERANCE = 1e-8
"""N: the same algorithm, only rounding differs (issue 24's bound)."""
POSE_TOLERANCE = 1e-9
"""m, rad."""


def _runs(library: Path, functions: NmpcFunctions, settings: NmpcSettings, steps: int, **loop: object) -> list:
    python = Nmpc(settings, functions=functions)
    native = NativeNmpc(library, python.problem)
    return [nmpc_closed_loop(c, "circle", steps, **loop) for c in (python, native)]


def _gaps(python: dict, native: dict) -> tuple[np.ndarray, float]:
    """The largest force difference at each step (N) and the largest pose difference (m, rad)."""
    assert np.array_equal(python["status"], native["status"])
    forces = np.abs(python["forces"] - native["forces"]).max(axis=1)
    return forces, float(np.abs(python["poses"] - native["poses"]).max())


@pytest.mark.parametrize(
    ("settings", "loop"),
    [
        (NmpcSettings(), {"prepare_next": True}),  # tracking (and the cold first step)
        (NmpcSettings(dF_max=1.0), {"prepare_next": True}),  # the tracking QP
        (NmpcSettings(x_max=0.03), {"prepare_next": True}),  # the full QP with slacks
        (NmpcSettings(offset_free=False, bias_correction=True), {"prepare_next": True}),  # the paper's bias
        (NmpcSettings(input_delay=1), {"prepare_next": True, "jacobi": True}),  # a fixed loop delay
        (NmpcSettings(noise_position=1e-5, noise_velocity=1e-3), {}),  # the step prepares itself
        (NmpcSettings(legs_only=True, leg_rates_from_lengths=True, noise_leg=1e-5), {"prepare_next": True}),
        (NmpcSettings(horizon=5, relinearise=5), {"prepare_next": True}),
    ],
    ids=["tracking", "force-change", "workspace", "bias", "fixed-delay", "noise", "legs", "short-horizon"],
)
def test_the_c_controller_steers_as_the_python_one(
    native_nmpc_library: Path, nmpc_functions: NmpcFunctions, settings: NmpcSettings, loop: dict
) -> None:
    forces, poses = _gaps(*_runs(native_nmpc_library, nmpc_functions, settings, 150, **loop))
    assert forces.max() <= FORCE_TOLERANCE, f"forces {forces.max():.3g} N apart (step {forces.argmax()})"
    assert poses <= POSE_TOLERANCE, f"poses {poses:.3g} m apart"


@pytest.mark.parametrize("jacobi", [False, True], ids=["gauss-seidel", "jacobi"])
def test_the_first_step_prepared_ahead_is_the_pythons_in_both_orders(
    native_nmpc_library: Path, nmpc_functions: NmpcFunctions, jacobi: bool
) -> None:
    """Prepared as the FMU prepares it: Jacobi order's first step is the one solved ahead, Gauss-Seidel's
    starts from the plan solved for its order and runs one QP (``first_step_qps``)."""
    runs = _runs(
        native_nmpc_library, nmpc_functions, NmpcSettings(), 120, prepare=True, prepare_next=True, jacobi=jacobi
    )
    forces, poses = _gaps(*runs)
    assert forces.max() <= FORCE_TOLERANCE, f"forces {forces.max():.3g} N apart (step {forces.argmax()})"
    assert poses <= POSE_TOLERANCE


@pytest.mark.parametrize("trajectory", ["circle", "eight"])
def test_a_cold_first_step_converges_in_as_many_qps_as_the_pythons(
    native_nmpc_library: Path, nmpc_functions: NmpcFunctions, trajectory: str
) -> None:
    """The converging iteration mixes its steps alike in both (the same depth and damping)."""
    from stewart_fmu.trajectories import get_trajectory

    pose, rate, _ = (values[0] for values in get_trajectory(trajectory).evaluate(0.0))
    state = np.r_[pose, np.zeros(6)]
    python = Nmpc(NmpcSettings(), functions=nmpc_functions)
    native = NativeNmpc(native_nmpc_library, python.problem)
    steps = [controller.step(state, pose, rate) for controller in (python, native)]
    assert steps[0].iterations > 5 and not steps[0].message  # converged, from rest: many QPs
    assert steps[1].iterations == steps[0].iterations and not steps[1].message
    np.testing.assert_allclose(steps[1].force, steps[0].force, rtol=0, atol=FORCE_TOLERANCE)


def test_a_first_step_with_other_inputs_than_prepared_starts_from_the_guess(
    native_nmpc_library: Path, nmpc_functions: NmpcFunctions
) -> None:
    python = Nmpc(NmpcSettings(), functions=nmpc_functions)
    native = NativeNmpc(native_nmpc_library, python.problem)
    home, rest = np.r_[0.0, 0.0, 0.55, np.zeros(9)], np.zeros(6)
    moved = home + np.r_[1e-4, 0.0, 0.0, 0.0, 0.0, 0.0, 1e-3, np.zeros(5)]  # not the state prepared for
    steps = []
    for controller in (python, native):
        controller.prepare(home, home[:6], rest)
        steps.append(controller.step(moved, home[:6] + 1e-4, rest))
    assert steps[1].iterations == steps[0].iterations
    np.testing.assert_allclose(steps[1].force, steps[0].force, rtol=0, atol=FORCE_TOLERANCE)


def test_the_c_controller_finds_the_loop_delay_as_the_python_one(
    native_nmpc_library: Path, nmpc_functions: NmpcFunctions
) -> None:
    """Jacobi order, a sensor a sample late: the delay found moves from 1 to 2 within the first steps.

    While the search tells the hypotheses apart, each takes a whole one-step error as a force, so
    rounding is amplified (1.8e-8 N measured at step 8); once settled the loops agree to rounding.
    """
    forces, poses = _gaps(
        *_runs(native_nmpc_library, nmpc_functions, NmpcSettings(), 200, prepare_next=True, jacobi=True, sensor_delay=1)
    )
    assert forces.max() <= 10 * FORCE_TOLERANCE, f"forces {forces.max():.3g} N apart"
    assert forces[100:].max() <= 1e-10, f"forces {forces[100:].max():.3g} N apart once settled"
    assert poses <= POSE_TOLERANCE


def test_bad_input_is_refused_with_the_pythons_message_and_changes_nothing(
    native_nmpc_library: Path, nmpc_functions: NmpcFunctions
) -> None:
    python = Nmpc(NmpcSettings(), functions=nmpc_functions)
    native = NativeNmpc(native_nmpc_library, python.problem)
    home, rest = np.r_[0.0, 0.0, 0.55, np.zeros(9)], np.zeros(6)
    bad_inputs = [
        (np.r_[np.nan, home[1:]], home[:6], rest),
        (home, np.r_[home[:5], np.inf], rest),
        (home, home[:6], np.r_[0.0, 0.0, -11.0, 0.0, 0.0, 0.0]),  # too fast
        (home, np.r_[0.0, 0.0, 2.0, 0.0, 0.0, 0.0], rest),  # unreachable
    ]
    for state, pose, rate in bad_inputs:
        with pytest.raises(ParameterError) as expected:
            python.step(state, pose, rate)
        with pytest.raises(ParameterError) as got:
            native.step(state, pose, rate)
        assert str(got.value) == str(expected.value)
    # neither remembers the refused steps: the same first step from here
    first = [c.step(home, home[:6], rest).force for c in (python, native)]
    np.testing.assert_allclose(first[1], first[0], rtol=0, atol=FORCE_TOLERANCE)


def test_a_state_taken_and_restored_replays_the_run(native_nmpc_library: Path, nmpc_functions: NmpcFunctions) -> None:
    """Mid-run state, ten steps on, back, the same ten steps: the same forces to the bit; a foreign state is refused."""
    controller = NativeNmpc(native_nmpc_library, Nmpc(NmpcSettings(), functions=nmpc_functions).problem)
    home, rest = np.r_[0.0, 0.0, 0.55, np.zeros(9)], np.zeros(6)
    controller.prepare(home, home[:6], rest)
    state = home.copy()
    for k in range(30):
        state[2] = 0.55 + 1e-4 * k
        controller.step(state, home[:6] + np.r_[0, 0, 1e-4 * (k + 1), 0, 0, 0], rest)
        controller.prepare_next()
    saved = controller.snapshot()

    def ten_steps() -> np.ndarray:
        forces = []
        for k in range(30, 40):
            state[2] = 0.55 + 1e-4 * k
            forces.append(controller.step(state, home[:6] + np.r_[0, 0, 1e-4 * (k + 1), 0, 0, 0], rest).force)
            controller.prepare_next()
        return np.array(forces)

    first = ten_steps()
    controller.restore(saved)
    np.testing.assert_array_equal(ten_steps(), first)
    other = NativeNmpc(native_nmpc_library, Nmpc(NmpcSettings(horizon=10), functions=nmpc_functions).problem)
    with pytest.raises(ParameterError, match="bytes|horizon"):
        other.restore(saved)
    with pytest.raises(ParameterError, match="horizon"):
        controller.restore(b"\0" * len(saved))


def test_the_state_from_the_legs_is_the_pythons(native_nmpc_library: Path, nmpc_functions: NmpcFunctions) -> None:
    """Forward kinematics from home, then in a closed loop measured by leg encoders only; refusals alike."""
    from stewart_fmu.model.platform import HOME_POSE, StewartPlatformModel

    model = StewartPlatformModel()
    settings = NmpcSettings(legs_only=True, leg_rates_from_lengths=True, noise_leg=1e-5)
    python = Nmpc(settings, functions=nmpc_functions)
    native = NativeNmpc(native_nmpc_library, python.problem)
    pose, rates = HOME_POSE + np.r_[0.02, -0.01, 0.03, 0.05, -0.04, 0.1], np.r_[0.1, 0.0, -0.2, 0.3, 0.1, 0.0]
    lengths, leg_rates = model.leg_lengths(pose), model.leg_rates(pose, rates)
    found = [c.state_from_legs(lengths, leg_rates) for c in (python, native)]
    np.testing.assert_allclose(found[1], found[0], rtol=0, atol=1e-12)
    for bad in (([0.1, 2.0] * 3, np.zeros(6)), (lengths, [0, 0, np.nan, 0, 0, 0])):
        messages = []
        for controller in (python, native):
            with pytest.raises(ParameterError) as error:
                controller.state_from_legs(*bad)
            messages.append(str(error.value))
        # (Newton's method diverges on lengths of no pose: where it stops, so the residual shown, is rounding's)
        parts = [re.sub(r"residual [^ ]+ m", "residual ... m", message) for message in messages]
        assert parts[0] == parts[1], messages

    def encoders(controller: object, plant: object) -> np.ndarray:  # the legs, differenced at 100 Hz
        history = encoders.previous.setdefault(id(controller), [])
        lengths = plant.leg_lengths
        rates = (lengths - history[-1]) / 0.01 if history else np.zeros(6)
        history.append(lengths)
        return controller.state_from_legs(lengths, rates)

    encoders.previous = {}
    runs = [
        nmpc_closed_loop(c, "circle", 120, prepare_next=True, sense=encoders)
        for c in (Nmpc(settings, functions=nmpc_functions), NativeNmpc(native_nmpc_library, python.problem))
    ]
    forces, poses = _gaps(*runs)
    assert forces.max() <= FORCE_TOLERANCE, f"forces {forces.max():.3g} N apart (step {forces.argmax()})"
    assert poses <= POSE_TOLERANCE
