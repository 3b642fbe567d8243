"""The NMPC with its real-time iteration in C against the same NMPC in Python (`make bench`).

Both controllers are :class:`~stewart_fmu.control.nmpc.Nmpc`; one has the Python solver
(shooting and staged QP over CasADi's compiled functions and its DAQP plugin), the other
:class:`~stewart_fmu.native.nmpc_rti.NativeRealTimeIteration` (the same in C, called through
ctypes). Everything else of the step (the estimator, the delay search, the preview) is the same
Python in both, so the ratio is what the C saves of the whole step; the C's own share is timed
apart on the step's QP. They run in turn, on the circle (tracking: the Riccati step) and with a
soft workspace bound (the full QP), and print the medians, 99th percentiles and their ratios.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from bench_nmpc import closed_loop, compiled_plant_step

from stewart_fmu.control.nmpc import Nmpc
from stewart_fmu.control.nmpc_functions import LIBRARY_NAME, NmpcFunctions
from stewart_fmu.control.nmpc_settings import NmpcSettings
from stewart_fmu.fmu.build import COMPILE_CACHE
from stewart_fmu.model.compiled import compile_function
from stewart_fmu.native.daqp import DaqpUnavailableError
from stewart_fmu.native.nmpc_rti import NativeRealTimeIteration, compile_rti

CASES = {"tracking": (NmpcSettings(), 1000), "workspace": (NmpcSettings(x_max=0.03), 400)}
"""Settings and steps of each circle run."""


def _solve_time(controller: Nmpc, rounds: int) -> float:
    """The median wall time of the solver's QP stage alone on the controller's last step (s)."""
    memory, solver = controller.memory, controller.solver
    solver.prepare_next(memory)
    intervals = solver.intervals(memory, memory.states[1], np.zeros((controller.settings.horizon, 6)))
    target = np.hstack([memory.states[1:, :6], memory.states[1:, 6:]])
    hold = np.tile(memory.previous_force, (controller.settings.horizon, 1))
    times = []
    for _ in range(rounds):
        start = time.perf_counter()
        solver.solve(memory, memory.states[0], intervals, target, hold)
        times.append(time.perf_counter() - start)
    return float(np.median(times))


def main(argv: list[str] | None = None) -> None:
    """Print the comparison (see the module's docstring)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=2, help="runs of each case by each solver, in turn")
    args = parser.parse_args(argv)
    library, message = compile_function(NmpcFunctions.build().all(), COMPILE_CACHE, LIBRARY_NAME)
    if library is None:
        raise SystemExit(f"error: cannot compile the NMPC functions: {message}")
    try:
        compile_rti(COMPILE_CACHE)
    except DaqpUnavailableError as error:
        raise SystemExit(f"error: {error}") from error
    functions, plant_step = NmpcFunctions.load(str(library)), compiled_plant_step()
    solvers = {"python": None, "c": lambda f, p: NativeRealTimeIteration(f, p, COMPILE_CACHE)}
    print("the NMPC's step (feedback + preparation, ms) with its real-time iteration in Python and in C")
    for case, (settings, steps) in CASES.items():
        times: dict[str, list[np.ndarray]] = {name: [] for name in solvers}
        solves: dict[str, list[float]] = {name: [] for name in solvers}
        rms: dict[str, float] = {}
        for _ in range(args.rounds):
            for name, solver in solvers.items():
                extra = {} if solver is None else {"solver": solver}
                controller = Nmpc(settings, functions=functions, **extra)
                run = closed_loop(controller, "circle", steps, f"{case} {name}", plant_step)
                times[name].append(run["times"][1:])  # (the first step is the prepared one)
                solves[name].append(_solve_time(controller, 50))
                rms[name] = run["rms"]
        for name in solvers:
            step = np.concatenate(times[name]) * 1e3
            print(
                f"  {case:>9} {name:>6}: median {np.median(step):.3f}  p99 {np.percentile(step, 99):.3f}  "
                f"max {step.max():.3f}  QP stage {np.median(solves[name]) * 1e3:.3f}  RMS {rms[name] * 1e3:.5f} mm"
            )
        python, c = (np.concatenate(times[n]) for n in solvers)
        ratio = np.median(python) / np.median(c)
        qp_ratio = np.median(solves["python"]) / np.median(solves["c"])
        print(f"  {case:>9} python / c: step {ratio:.2f} x, QP stage {qp_ratio:.2f} x")


if __name__ == "__main__":
    main()
