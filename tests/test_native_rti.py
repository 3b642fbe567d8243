"""The real-time iteration in C (shooting, Riccati recursion, staged QP with DAQP) is the Python one's twin.

Two controllers, one with the Python solver and one with the C solver, run the same closed
loop; everything around the solver (estimator, delay search, first step) is the same Python.
Where the C differs, the forces part and the loops drift apart, so agreement at every step of
loops whose bounds are active is the check. The C keeps the Python controller's memory layout,
so the pieces are also compared one by one on the same arrays.
"""

from __future__ import annotations

import copy
import platform
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import nmpc_closed_loop

from stewart_fmu.control.nmpc import Nmpc
from stewart_fmu.control.nmpc_functions import NmpcFunctions
from stewart_fmu.control.nmpc_settings import NmpcSettings
from stewart_fmu.control.rti import RealTimeIteration
from stewart_fmu.fmu.build import COMPILE_CACHE
from stewart_fmu.model.parameters import PlatformParameters
from stewart_fmu.native.nmpc_rti import NativeRealTimeIteration, NativeRti, compile_rti

FORCE_TOLERANCE = 1e-8
"""N: the same algorithm, only rounding differs (issue 24's bound)."""
POSE_TOLERANCE = 1e-9
"""m, rad."""


@pytest.fixture(scope="module")
def rti_cache(native_nmpc_library: Path) -> Path:
    """The cache holding the compiled real-time iteration (the build's: its object is the NMPC FMU's)."""
    return COMPILE_CACHE


def _pair(settings: NmpcSettings, functions: NmpcFunctions, cache: Path, params: PlatformParameters | None = None):
    python = Nmpc(settings, params, functions=functions)
    native = Nmpc(settings, params, functions=functions, solver=lambda f, p: NativeRealTimeIteration(f, p, cache))
    return python, native


def _assert_same_loops(python: dict, native: dict) -> None:
    force_gap = float(np.abs(python["forces"] - native["forces"]).max())
    pose_gap = float(np.abs(python["poses"] - native["poses"]).max())
    assert force_gap <= FORCE_TOLERANCE, f"forces {force_gap:.3g} N apart"
    assert pose_gap <= POSE_TOLERANCE, f"poses {pose_gap:.3g} m apart"
    assert np.array_equal(python["status"], native["status"])


@pytest.mark.parametrize(
    ("settings", "steps", "stages"),
    [
        (NmpcSettings(), 300, {1}),  # tracking: the unbounded Riccati step
        (NmpcSettings(dF_max=1.0), 60, {2}),  # the force change bound: the tracking QP
        (NmpcSettings(x_max=0.03), 200, {3}),  # a soft workspace bound: the full QP with slacks
    ],
    ids=["tracking", "force-change-bound", "soft-workspace-bound"],
)
def test_the_c_solver_steers_the_closed_loop_as_the_python_one(
    nmpc_functions: NmpcFunctions, rti_cache: Path, settings: NmpcSettings, steps: int, stages: set[int]
) -> None:
    python, native = _pair(settings, nmpc_functions, rti_cache)
    expected = nmpc_closed_loop(python, "circle", steps, prepare=True, prepare_next=True)
    got = nmpc_closed_loop(native, "circle", steps, prepare=True, prepare_next=True)
    _assert_same_loops(expected, got)
    answered = np.bincount(native.solver.qp.stages, minlength=4)
    for stage in stages:  # the stage the case is about answered often
        assert answered[stage] >= 10, answered


def test_the_c_solver_follows_the_estimator_and_the_delay_search(
    nmpc_functions: NmpcFunctions, rti_cache: Path
) -> None:
    """Jacobi order and a sensor a sample late: the search moves the delay, the models are forgotten and remade.

    (Not with a heavier plant as well: that loop amplifies rounding by itself, to newtons over
    250 steps from a 1e-13 change of every measurement, in the Python controller alone.)
    """
    python, native = _pair(NmpcSettings(), nmpc_functions, rti_cache)
    runs = [nmpc_closed_loop(c, "eight", 250, prepare=True, jacobi=True, sensor_delay=1) for c in (python, native)]
    _assert_same_loops(*runs)
    assert runs[1]["delays"][0] == 1 and runs[1]["delays"][-1] == 2  # the search moved the delay


@pytest.mark.parametrize("horizon", [2, 40])
def test_one_build_serves_every_horizon(nmpc_functions: NmpcFunctions, rti_cache: Path, horizon: int) -> None:
    python, native = _pair(NmpcSettings(horizon=horizon), nmpc_functions, rti_cache)
    runs = [nmpc_closed_loop(c, "circle", 80, prepare_next=True) for c in (python, native)]
    _assert_same_loops(*runs)


def test_each_piece_gives_the_python_numbers_on_the_same_arrays(nmpc_functions: NmpcFunctions, rti_cache: Path) -> None:
    controller = Nmpc(NmpcSettings(x_max=0.03), functions=nmpc_functions)
    nmpc_closed_loop(controller, "circle", 120)
    memory, solver = controller.memory, controller.solver
    assert isinstance(solver, RealTimeIteration)
    native = NativeRealTimeIteration(nmpc_functions, controller.problem, rti_cache)
    n = controller.settings.horizon
    plan, states = solver.shooting.points(memory, memory.states[1], np.zeros((n, 6)))
    expected_memory, got_memory = copy.deepcopy(memory), copy.deepcopy(memory)
    expected = solver.shooting.linearise_every(expected_memory, plan, states, exact=True)
    got = native.shooting.linearise_every(got_memory, plan, states, exact=True)
    for name in ("ends", "lengths", "leg_jacobians"):
        np.testing.assert_allclose(getattr(got, name), getattr(expected, name), rtol=0, atol=1e-12, err_msg=name)
    for name in ("model_a", "model_b"):
        np.testing.assert_allclose(getattr(got_memory, name), getattr(expected_memory, name), rtol=0, atol=1e-12)
    riccati = [solver.qp.riccati_matrices(memory.terminal_weight, memory.model_a[1:], memory.model_b[1:])]
    riccati.append(native.qp.riccati_matrices(memory.terminal_weight, memory.model_a[1:], memory.model_b[1:]))
    for python_part, c_part in zip(*riccati, strict=True):
        np.testing.assert_allclose(c_part, python_part, rtol=1e-12, atol=1e-12)
    # the QP of a step whose workspace bound is active, from the same memory
    target = np.hstack([states[1:, :6] + 0.01, states[1:, 6:]])
    hold = np.tile(memory.previous_force, (n, 1))
    answers = [
        s.qp.solve(m, states[0], i, target, hold)
        for s, m, i in ((solver, expected_memory, expected), (native, got_memory, got))
    ]
    assert native.qp.stages[-1] == 3
    np.testing.assert_allclose(answers[1].forces, answers[0].forces, rtol=0, atol=FORCE_TOLERANCE)
    np.testing.assert_allclose(answers[1].predicted, answers[0].predicted, rtol=0, atol=POSE_TOLERANCE)


def test_a_qp_with_unusable_data_fails_with_a_reason_as_in_python(
    nmpc_functions: NmpcFunctions, rti_cache: Path
) -> None:
    controller = Nmpc(NmpcSettings(dF_max=1.0), functions=nmpc_functions)
    nmpc_closed_loop(controller, "circle", 20)
    memory = controller.memory
    native = NativeRealTimeIteration(nmpc_functions, controller.problem, rti_cache)
    n = controller.settings.horizon
    plan, states = native.shooting.points(memory, memory.states[1], np.zeros((n, 6)))
    intervals = native.shooting.linearise_every(memory, plan, states)
    target = np.hstack([states[1:, :6], states[1:, 6:]])
    hold = np.full((n, 6), np.nan)  # (a diverged inverse dynamics)
    answer = native.qp.solve(memory, states[0], intervals, target, hold)
    assert answer.forces is None
    assert answer.message.startswith(("QP failed", "QP rejected"))
    python = controller.solver.qp.solve(memory, states[0], intervals, target, hold)
    assert python.forces is None  # the Python solver refuses it too


def test_a_declaration_the_c_cannot_take_is_refused_with_a_reason(
    nmpc_functions: NmpcFunctions, rti_cache: Path
) -> None:
    from stewart_fmu.control.nmpc_problem import COST_TERMS

    controller = Nmpc(NmpcSettings(), functions=nmpc_functions, cost_terms=COST_TERMS[:2])
    library = compile_rti(rti_cache)
    with pytest.raises(ValueError, match="cost terms"):
        NativeRti(library, controller.problem)


def _processor_has_avx() -> bool:
    cpuinfo = Path("/proc/cpuinfo")
    lines = cpuinfo.read_text().splitlines() if cpuinfo.is_file() else []
    return any(line.startswith("flags") and "avx" in line.split(":", 1)[-1].split() for line in lines)


def test_the_avx_copy_of_the_generated_functions_gives_the_portable_bits(
    nmpc_functions: NmpcFunctions, rti_cache: Path
) -> None:
    """The generated functions on the copy the C picks here (AVX, on x86-64 Linux with AVX) and on the
    portable one: a loop through the shooting's and the Riccati recursion's (a first step's exact
    sensitivities, the soft bound's full QP), then the hold forces along the loop's poses."""
    runs, copies = [], []
    for avx in (True, False):
        controller = Nmpc(
            NmpcSettings(x_max=0.03),
            functions=nmpc_functions,
            solver=lambda f, p, avx=avx: NativeRealTimeIteration(f, p, rti_cache, avx=avx),
        )
        runs.append(nmpc_closed_loop(controller, "circle", 200, prepare=True, prepare_next=True))
        copies.append(controller.solver.uses_avx)
        assert np.bincount(controller.solver.qp.stages, minlength=4)[3] >= 10  # the full QP answered
    on_avx = _processor_has_avx() and sys.platform == "linux" and platform.machine() == "x86_64"
    assert copies == [on_avx, False]
    for name in ("forces", "poses", "status"):
        assert np.array_equal(runs[0][name], runs[1][name]), f"{name} differ between the two copies"
    native = controller.solver.shooting.native
    poses = runs[0]["poses"]
    rates, accelerations = np.gradient(poses, 0.01, axis=0), np.gradient(np.gradient(poses, 0.01, axis=0), 0.01, axis=0)
    holds = []
    for avx in (True, False):
        assert native.use_avx(avx) == (avx and on_avx)
        holds.append(np.array([native.hold(*point) for point in zip(poses, rates, accelerations, strict=True)]))
    assert np.all(np.isfinite(holds[0])) and np.abs(holds[0]).max() > 1.0  # (forces that hold the platform up)
    assert np.array_equal(holds[0], holds[1]), "hold forces differ between the two copies"
