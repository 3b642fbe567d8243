"""The NMPC controller all in C against the Python NMPC, on the same plant (`make bench`).

Both start from rest at home, cold (no preparation in initialization, so that the first step's
converging iteration is timed too), and step the circle: 1000 steps tracking, 400 with the soft
workspace bound ``x_max = 0.03`` (the full QP most steps). Each step is timed from the call to
the forces (feedback) and with the preparation that follows; the C is called through ctypes,
whose cost (some microseconds a call) is in its figures. The two run in turn, in one process,
and the ratios are printed; then the IPOPT baseline (the same problem solved to convergence
every step) on the first steps of the tracking case, against both.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from bench_nmpc import compiled_nmpc_functions, compiled_plant_step
from tqdm import tqdm

from stewart_fmu.control.nmpc import Nmpc
from stewart_fmu.control.nmpc_baseline import LIBRARY_NAME as BASELINE_LIBRARY
from stewart_fmu.control.nmpc_baseline import IpoptNmpc, ResidualFunctions
from stewart_fmu.control.nmpc_settings import NmpcSettings
from stewart_fmu.fmu.build import COMPILE_CACHE
from stewart_fmu.model.compiled import compile_function
from stewart_fmu.model.parameters import PlatformParameters
from stewart_fmu.model.plant import Plant
from stewart_fmu.native.daqp import DaqpUnavailableError
from stewart_fmu.native.nmpc_controller import NativeNmpc
from stewart_fmu.native.nmpc_rti import compile_rti
from stewart_fmu.trajectories import get_trajectory

STEP = 0.01
CASES = {"tracking": (NmpcSettings(), 1000), "workspace": (NmpcSettings(x_max=0.03), 400)}
"""Settings and steps of each circle run."""


def _run(controller: object, steps: int, label: str, plant_step: object) -> dict[str, np.ndarray | float]:
    """Step ``controller`` on the plant: feedback and whole-step times (s), first step (s), RMS error (m)."""
    plant, reference = Plant(step_function=plant_step), get_trajectory("circle")
    feedback, whole, errors = [], [], []
    for k in tqdm(range(steps), desc=label, leave=False, unit="step"):
        pose, rate, _ = reference.evaluate((k + 1) * STEP)
        start = time.perf_counter()
        result = controller.step(np.concatenate([plant.pose, plant.rates]), pose[0], rate[0])
        middle = time.perf_counter()
        controller.prepare_next()
        end = time.perf_counter()
        feedback.append(middle - start)
        whole.append(end - start)
        plant.step(result.force, STEP)
        errors.append(np.linalg.norm(plant.pose[:3] - pose[0][:3]))
    after = np.array(errors[100:])
    return {
        "feedback": np.array(feedback[1:]),
        "whole": np.array(whole[1:]),
        "first": feedback[0],
        "rms": float(np.sqrt(np.mean(after**2))),
    }


def main(argv: list[str] | None = None) -> None:
    """Print the comparison (see the module's docstring)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=2, help="runs of each case by each controller, in turn")
    parser.add_argument("--ipopt-steps", type=int, default=300, help="steps of the IPOPT baseline (0: skip)")
    args = parser.parse_args(argv)
    functions = compiled_nmpc_functions()
    try:
        native_library = compile_rti(COMPILE_CACHE)
    except DaqpUnavailableError as error:
        raise SystemExit(f"error: {error}") from error
    plant_step = compiled_plant_step()
    print("the NMPC's step from rest on the circle (ms): Python controller against the controller in C")
    tracking: dict[str, float] = {}
    for case, (settings, steps) in CASES.items():
        runs: dict[str, list[dict]] = {"python": [], "c": []}
        for _ in range(args.rounds):
            python = Nmpc(settings, functions=functions)
            runs["python"].append(_run(python, steps, f"{case} python", plant_step))
            runs["c"].append(_run(NativeNmpc(native_library, python.problem), steps, f"{case} c", plant_step))
        medians = {}
        for name, done in runs.items():
            feedback = np.concatenate([r["feedback"] for r in done]) * 1e3
            whole = np.concatenate([r["whole"] for r in done]) * 1e3
            first = max(r["first"] for r in done) * 1e3
            medians[name] = np.median(whole)
            print(
                f"  {case:>9} {name:>6}: step median {np.median(whole):.3f}  p99 {np.percentile(whole, 99):.3f}  "
                f"max {whole.max():.3f}  (feedback median {np.median(feedback):.3f}, max {feedback.max():.3f})  "
                f"first step {first:.1f}  RMS {done[-1]['rms'] * 1e3:.5f} mm"
            )
        print(f"  {case:>9} python / c: step median {medians['python'] / medians['c']:.2f} x")
        tracking = medians if case == "tracking" else tracking
    if args.ipopt_steps:
        baseline = _ipopt(CASES["tracking"][0], functions)
        done = _run(baseline, args.ipopt_steps, "tracking ipopt", plant_step)
        whole = done["whole"] * 1e3
        print(
            f"   tracking  ipopt: step median {np.median(whole):.3f}  p99 {np.percentile(whole, 99):.3f}  "
            f"max {whole.max():.3f}  (its first {args.ipopt_steps} steps; solved to convergence every step)"
        )
        print(
            f"   tracking  ipopt / python: {np.median(whole) / tracking['python']:.0f} x, "
            f"ipopt / c: {np.median(whole) / tracking['c']:.0f} x (step medians)"
        )


def _ipopt(settings: NmpcSettings, functions: object) -> IpoptNmpc:
    """The IPOPT baseline with its derivatives compiled (cached; gcc takes minutes the first time)."""
    derivatives = ResidualFunctions.build(PlatformParameters())
    library, message = compile_function(derivatives.all(), COMPILE_CACHE, BASELINE_LIBRARY)
    if library is None:
        raise SystemExit(f"error: cannot compile the baseline's functions: {message}")
    compiled = ResidualFunctions.load(str(library), PlatformParameters())
    return IpoptNmpc(settings, functions=functions, derivatives=compiled)


if __name__ == "__main__":
    main()
