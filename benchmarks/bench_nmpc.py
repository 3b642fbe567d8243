"""NMPC benchmark (`make bench`): time per 0.01 s control step, and a whole scenario's wall time.

In one process and on the same closed loop (trajectory II from rest at home, 300 steps):
- the NMPC with its prediction functions compiled (as shipped in NMPC.fmu) against the same
  NMPC in CasADi's SX virtual machine (the baseline);
- where the compiled step's time goes: the interval linearisation (all N at once), the QP,
  and the rest (reference preview, inverse dynamics, condensing in numpy);
- both against the 10 ms real-time budget of a 100 Hz loop.
Then one whole reference scenario (circle_osc_nmpc, 20 s, the three FMUs and the master).
Absolute times on shared machines drift; the ratios are the figures to compare.
"""

from __future__ import annotations

import argparse
import platform
import time
from pathlib import Path

import numpy as np

from stewart_fmu.control.nmpc import Nmpc
from stewart_fmu.control.nmpc_functions import LIBRARY_NAME, NmpcFunctions
from stewart_fmu.cosim.master import Master
from stewart_fmu.cosim.scenario import load_scenario
from stewart_fmu.fmu.build import COMPILE_CACHE
from stewart_fmu.model.compiled import compile_function
from stewart_fmu.model.plant import Plant
from stewart_fmu.trajectories import get_trajectory

REPO = Path(__file__).resolve().parents[1]
STEP = 0.01


def closed_loop(controller: Nmpc, steps: int) -> tuple[np.ndarray, float]:
    """Step times (s) of ``controller`` on trajectory II, and the RMS position error after 1 s (m)."""
    plant, reference = Plant(), get_trajectory("circle_osc")
    times, errors = [], []
    for k in range(steps):
        pose, rate, _ = reference.evaluate((k + 1) * STEP)
        result = controller.step(np.concatenate([plant.pose, plant.rates]), pose[0], rate[0])
        times.append(result.solve_time)
        plant.step(result.force, STEP)
        errors.append(np.linalg.norm(plant.pose[:3] - pose[0][:3]))
    after = np.array(errors[int(1 / STEP) :]) if steps > 1 / STEP else np.array(errors)
    return np.array(times), float(np.sqrt(np.mean(after**2)))


def part_time(call: object, repeats: int = 50) -> float:
    """Mean time of a bound CasADi buffer call (s)."""
    call()
    start = time.perf_counter()
    for _ in range(repeats):
        call()
    return (time.perf_counter() - start) / repeats


def summary(times: np.ndarray) -> str:
    return (
        f"median {np.median(times) * 1e3:7.2f} ms   p95 {np.percentile(times, 95) * 1e3:7.2f} ms   "
        f"max {times.max() * 1e3:7.2f} ms"
    )


def main(argv: list[str] | None = None) -> None:
    """Run the benchmark and print the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=300, help="closed-loop steps (default 300)")
    parser.add_argument("--baseline-steps", type=int, default=60, help="steps of the uncompiled baseline")
    parser.add_argument("--no-scenario", action="store_true", help="skip the 20 s scenario")
    args = parser.parse_args(argv)

    uncompiled = NmpcFunctions.build()
    library, message = compile_function(uncompiled.all(), COMPILE_CACHE, LIBRARY_NAME)
    if library is None:
        raise SystemExit(f"error: cannot compile the NMPC functions: {message}")
    compiled = NmpcFunctions.load(str(library))

    controller = Nmpc(functions=compiled)
    fast, fast_rms = closed_loop(controller, args.steps)
    stage, qp = part_time(controller._stage_map), part_time(controller._qp)
    slow, slow_rms = closed_loop(Nmpc(functions=uncompiled), args.baseline_steps)
    fast_same = fast[: args.baseline_steps]

    n = controller.settings.horizon
    print(f"machine: {platform.processor() or platform.machine()}, Python {platform.python_version()}")
    print(f"NMPC per 0.01 s step, N = {n}, trajectory II from rest")
    print(f"  compiled ({args.steps} steps)           {summary(fast)}")
    print(f"  uncompiled baseline ({args.baseline_steps} steps)  {summary(slow)}")
    print(
        f"  ratio uncompiled / compiled (same {args.baseline_steps} steps): "
        f"{np.median(slow) / np.median(fast_same):.1f} x (median)"
    )
    print(f"  compiled median / real-time budget: {np.median(fast) / STEP:.2f}")
    print("where the compiled step goes (mean)")
    print(f"  linearise {n} intervals (2 threads)  {stage * 1e3:7.2f} ms   {stage / np.median(fast):.2f} of the step")
    print(f"  dense QP (DAQP)                   {qp * 1e3:7.2f} ms   {qp / np.median(fast):.2f} of the step")
    print(f"tracking: RMS position error after 1 s {fast_rms * 1e3:.4f} mm (compiled, {args.steps} steps)")
    if args.baseline_steps > 1 / STEP:
        print(f"          uncompiled baseline {slow_rms * 1e3:.4f} mm")

    if not args.no_scenario:
        folder = REPO / "scenarios" / "circle_osc_nmpc"
        start = time.perf_counter()
        Master(load_scenario(folder), progress=False).run()
        wall = time.perf_counter() - start
        print(f"whole scenario circle_osc_nmpc (20 s, 2000 steps): {wall:.1f} s wall, {20 / wall:.2f} x real time")


if __name__ == "__main__":
    main()
