"""The NMPC with its real-time iteration in C against the same NMPC in Python (`make bench`).

Both controllers are :class:`~stewart_fmu.control.nmpc.Nmpc`; one has the Python solver
(shooting and staged QP over CasADi's compiled functions and its DAQP plugin), the other
:class:`~stewart_fmu.native.nmpc_rti.NativeRealTimeIteration` (the same in C, called through
ctypes). Everything else of the step (the estimator, the delay search, the preview) is the same
Python in both, so the ratio is what the C saves of the whole step; the C's own share is timed
apart on the step's QP. They run in turn, on the circle (tracking: the Riccati step) and with a
soft workspace bound (the full QP), and print the medians, 99th percentiles and their ratios.
Then the C's generated model functions per call, on their portable copy and on their AVX one
(where the C has it) in turn.
"""

from __future__ import annotations

import argparse
import copy
from collections.abc import Callable

import numpy as np
from bench_native_qp import median_wall_time
from bench_nmpc import closed_loop, compiled_nmpc_functions, compiled_plant_step

from stewart_fmu.control import kalman
from stewart_fmu.control.nmpc import Nmpc
from stewart_fmu.control.nmpc_settings import NmpcSettings
from stewart_fmu.fmu.build import COMPILE_CACHE
from stewart_fmu.native.daqp import DaqpUnavailableError
from stewart_fmu.native.nmpc_estimate import NativeEstimator
from stewart_fmu.native.nmpc_rti import NativeRealTimeIteration, compile_rti
from stewart_fmu.native.nmpc_search import NativeDelaySearch

CASES = {"tracking": (NmpcSettings(), 1000), "workspace": (NmpcSettings(x_max=0.03), 400)}
"""Settings and steps of each circle run."""


def _solve_time(controller: Nmpc, rounds: int) -> float:
    """The median wall time of the solver's QP stage alone on the controller's last step (s)."""
    memory, solver = controller.memory, controller.solver
    solver.prepare_next(memory)
    intervals = solver.intervals(memory, memory.states[1], np.zeros((controller.settings.horizon, 6)))
    target = np.hstack([memory.states[1:, :6], memory.states[1:, 6:]])
    hold = np.tile(memory.previous_force, (controller.settings.horizon, 1))
    return median_wall_time(lambda: solver.solve(memory, memory.states[0], intervals, target, hold), rounds)


def _pieces(python: Nmpc, c: Nmpc, library: object, rounds: int) -> dict[str, tuple[float, float]]:
    """Each piece of a tracking step in Python and in C on the same memory (median s each).

    The C is called through ctypes, whose own cost (some microseconds a call) is included.
    """
    memory = python.memory
    problem, h = python.problem, python.settings.sample_time
    x0 = memory.states[1]
    n = python.settings.horizon
    target, hold = np.hstack([memory.states[1:, :6], memory.states[1:, 6:]]), np.tile(memory.previous_force, (n, 1))

    def preparation(controller: Nmpc) -> Callable[[], object]:
        def run() -> None:
            fresh = copy.deepcopy(memory)
            fresh.next = None
            controller.solver.prepare_next(fresh)

        return run

    def feedback(controller: Nmpc) -> Callable[[], object]:
        prepared = copy.deepcopy(memory)
        prepared.next = None
        controller.solver.prepare_next(prepared)
        intervals = prepared.next

        def run() -> None:
            fresh = copy.deepcopy(prepared)
            fresh.next = copy.deepcopy(intervals)
            controller.solver.solve(fresh, x0, controller.solver.intervals(fresh, x0, hold), target, hold)

        return run

    f = kalman.transition(memory.model_a[0], memory.model_b[0], h)
    process, noise = kalman.process_noise(python.settings), kalman.measurement_noise(python.settings, None)
    estimator = NativeEstimator(library)
    search = NativeDelaySearch(c.solver.qp.native)
    searched = copy.deepcopy(memory)
    copying = median_wall_time(lambda: copy.deepcopy(memory), rounds)  # (each step piece copies the memory first)
    pieces = {
        "preparation (shooting, Riccati)": (
            median_wall_time(preparation(python), rounds) - copying,
            median_wall_time(preparation(c), rounds) - copying,
        ),
        "feedback (first interval, QP)": (
            median_wall_time(feedback(python), rounds) - 2 * copying,
            median_wall_time(feedback(c), rounds) - 2 * copying,
        ),
        "Kalman gain": (
            median_wall_time(lambda: kalman.prepare_update(memory.covariance, f, process, noise), rounds),
            median_wall_time(
                lambda: estimator.prepare_update(memory.covariance, f, process, noise, kalman.STATE), rounds
            ),
        ),
        "delay hypotheses' predictions": (
            median_wall_time(lambda: python._delay_search.predict(searched, problem.model_vector, h), rounds),
            median_wall_time(lambda: search.predict(searched), rounds),
        ),
    }
    return pieces


def _model_costs(c: Nmpc, rounds: int) -> dict[str, dict[bool, float]]:
    """The C's cost per call of the generated model functions (s), on each copy it has, from calls over the horizon.

    What a native step cannot go below: the feedback linearises one interval, the preparation
    ``relinearise - 1`` more, the other intervals' end states, the Riccati stages and the hold
    forces. Keyed by function, then by the copy (True: the AVX one, where the C has it; False:
    the portable one, timed in turn with it).
    """
    native, memory = c.solver.qp.native, copy.deepcopy(c.memory)
    n = c.settings.horizon
    intervals = c.solver.shooting.at_points(memory.plan, memory.states)
    every = np.arange(n)
    a_rest, b_rest = memory.model_a[1:], memory.model_b[1:]
    pose, rate = memory.states[1, :6], memory.states[1, 6:]
    calls = {
        "nmpc_stage (frozen sensitivities)": (
            lambda: native.linearise(intervals, memory, every, False, memory.disturbance),
            n,
        ),
        "nmpc_exact_stage (a first step's)": (
            lambda: native.linearise(intervals, memory, every, True, memory.disturbance),
            n,
        ),
        "nmpc_interval (an end state)": (lambda: native.ends(intervals, every, memory.disturbance), n),
        "nmpc_lq_matrix (a Riccati stage)": (
            lambda: native.riccati_matrices(memory.terminal_weight, a_rest, b_rest),
            n - 1,
        ),
        "nmpc_hold (the preview's forces)": (lambda: native.hold(pose, rate, np.zeros(6)), 1),
    }
    copies = [True, False] if native.use_avx(True) else [False]
    costs: dict[str, dict[bool, float]] = {name: {} for name in calls}
    for name, (call, count) in calls.items():
        for avx in copies:
            native.use_avx(avx)
            costs[name][avx] = median_wall_time(call, rounds) / count
    native.use_avx(True)
    return costs


def main(argv: list[str] | None = None) -> None:
    """Print the comparison (see the module's docstring)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=2, help="runs of each case by each solver, in turn")
    args = parser.parse_args(argv)
    functions = compiled_nmpc_functions()
    try:
        rti = compile_rti(COMPILE_CACHE)
    except DaqpUnavailableError as error:
        raise SystemExit(f"error: {error}") from error
    plant_step = compiled_plant_step()
    solvers = {"python": None, "c": lambda f, p: NativeRealTimeIteration(f, p, COMPILE_CACHE)}
    print("the NMPC's step (feedback + preparation, ms) with its real-time iteration in Python and in C")
    for case, (settings, steps) in CASES.items():
        times: dict[str, list[np.ndarray]] = {name: [] for name in solvers}
        solves: dict[str, list[float]] = {name: [] for name in solvers}
        rms: dict[str, float] = {}
        controllers: dict[str, Nmpc] = {}
        for _ in range(args.rounds):
            for name, solver in solvers.items():
                extra = {} if solver is None else {"solver": solver}
                controller = Nmpc(settings, functions=functions, **extra)
                run = closed_loop(controller, "circle", steps, f"{case} {name}", plant_step)
                times[name].append(run["times"][1:])  # (the first step is the prepared one)
                solves[name].append(_solve_time(controller, 50))
                rms[name] = run["rms"]
                controllers[name] = controller
        for name in solvers:
            step = np.concatenate(times[name]) * 1e3
            print(
                f"  {case:>9} {name:>6}: median {np.median(step):.3f}  p99 {np.percentile(step, 99):.3f}  "
                f"max {step.max():.3f}  QP stage {np.median(solves[name]) * 1e3:.3f}  RMS {rms[name] * 1e3:.5f} mm"
            )
        if case == "tracking":
            print("  the pieces of a tracking step (ms, median; the C through ctypes):")
            for piece, (in_python, in_c) in _pieces(controllers["python"], controllers["c"], rti, 200).items():
                ratio = in_python / in_c
                print(f"    {piece:>32}: python {in_python * 1e3:.4f}  c {in_c * 1e3:.4f}  ratio {ratio:.1f} x")
            print("  the generated model functions in the C (us per call; the AVX copy where the C has one):")
            for function, cost in _model_costs(controllers["c"], 100).items():
                line = f"    {function:>34}: portable {cost[False] * 1e6:.1f}"
                if True in cost:
                    line += f"  AVX {cost[True] * 1e6:.1f}  portable / AVX {cost[False] / cost[True]:.2f} x"
                print(line)
        python, c = (np.concatenate(times[n]) for n in solvers)
        ratio = np.median(python) / np.median(c)
        qp_ratio = np.median(solves["python"]) / np.median(solves["c"])
        print(f"  {case:>9} python / c: step {ratio:.2f} x, QP stage {qp_ratio:.2f} x")


if __name__ == "__main__":
    main()
