"""NMPC benchmark (`make bench`): the real-time iteration against IPOPT solving the same problem.

In one process, on the same closed loop (the plant, its RK4 step compiled as in the plant FMU,
from rest at home, the same 300 steps of each reference trajectory):
- (a) the project's NMPC as shipped in NMPC.fmu (one real-time iteration per step, compiled);
- (b) the textbook baseline: the same model, horizon, weights and bounds written with CasADi's
  ``Opti`` and solved to convergence by IPOPT at every step, warm started
  (:class:`~stewart_fmu.control.nmpc_baseline.IpoptNmpc`, its derivatives compiled);
- for reference, (a) with every interval linearised afresh at every step (the classic
  real-time iteration) and (a) uncompiled.
It prints the time per step (median, 95th percentile, maximum) of each, their ratio (the
figure of merit: absolute times on shared machines drift), the RMS position errors after
1 s on each trajectory, where (a)'s step goes, and the wall time of one whole NMPC scenario
(three FMUs and the master, 20 s simulated). (a)'s step is its feedback phase (measurement to
forces, the FMU's ``solve_time``) and the preparation of the next step that follows it
(``preparation_time``): both are timed, and their sum is the work per step.
"""

from __future__ import annotations

import argparse
import platform
import time
from pathlib import Path

import numpy as np
from tqdm import tqdm

from stewart_fmu.control.nmpc import Nmpc
from stewart_fmu.control.nmpc_baseline import LIBRARY_NAME as BASELINE_LIBRARY
from stewart_fmu.control.nmpc_baseline import IpoptNmpc, ResidualFunctions
from stewart_fmu.control.nmpc_functions import LIBRARY_NAME, NmpcFunctions
from stewart_fmu.control.nmpc_settings import NmpcSettings
from stewart_fmu.cosim.master import Master
from stewart_fmu.cosim.ssp import load_scenario, swap_fmus
from stewart_fmu.fmu.build import COMPILE_CACHE
from stewart_fmu.model.compiled import compile_function
from stewart_fmu.model.parameters import PlatformParameters
from stewart_fmu.model.plant import Plant, compile_step, load_step
from stewart_fmu.model.platform import StewartPlatformModel
from stewart_fmu.trajectories import TRAJECTORIES, get_trajectory

REPO = Path(__file__).resolve().parents[1]
STEP = 0.01


def compiled_nmpc_functions() -> NmpcFunctions:
    """The NMPC's prediction functions, compiled as the NMPC FMU ships them (exits where gcc fails)."""
    library, message = compile_function(NmpcFunctions.build().all(), COMPILE_CACHE, LIBRARY_NAME)
    if library is None:
        raise SystemExit(f"error: cannot compile the NMPC functions: {message}")
    return NmpcFunctions.load(str(library))


def compiled_plant_step() -> object:
    """The plant's compiled RK4 step, as the plant FMU runs it (None where gcc is missing)."""
    library, _ = compile_step(StewartPlatformModel().functions, COMPILE_CACHE)
    return None if library is None else load_step(library)


def closed_loop(controller: Nmpc, trajectory: str, steps: int, label: str, plant_step: object = None) -> dict:
    """Run ``controller`` on the plant for ``steps`` steps of ``trajectory``.

    ``plant_step`` is the plant's compiled step (:func:`compiled_plant_step`): an uncompiled
    plant would evict the NMPC's code from the cache between steps far more than the plant FMU.

    Like the NMPC FMU, the controller first prepares its first step from the initial state
    and reference (:meth:`Nmpc.prepare`); that time is reported apart from the steps'. After
    each step it prepares the next (:meth:`Nmpc.prepare_next`).

    Returns
    -------
    dict
        ``feedback`` and ``times`` (s per step: the feedback phase, and with the preparation
        that followed it), ``prepare`` (s), ``rms`` (RMS position error after 1 s, or over the
        whole run when it is shorter, m), ``max_force`` (N).

    """
    plant, reference = Plant(step_function=plant_step), get_trajectory(trajectory)
    feedback, times, errors, forces = [], [], [], []
    pose, rate, _ = reference.evaluate(0.0)
    start = time.perf_counter()
    controller.prepare(np.concatenate([plant.pose, plant.rates]), pose[0], rate[0])
    prepare = time.perf_counter() - start
    for k in tqdm(range(steps), desc=f"{label:>12} {trajectory}", leave=False, unit="step"):
        pose, rate, _ = reference.evaluate((k + 1) * STEP)
        result = controller.step(np.concatenate([plant.pose, plant.rates]), pose[0], rate[0])
        feedback.append(result.solve_time)
        times.append(result.solve_time + controller.prepare_next())
        forces.append(result.force)
        plant.step(result.force, STEP)
        errors.append(np.linalg.norm(plant.pose[:3] - pose[0][:3]))
    after = np.array(errors[int(1 / STEP) :] if steps > 1 / STEP else errors)
    return {
        "feedback": np.array(feedback),
        "times": np.array(times),
        "prepare": prepare,
        "rms": float(np.sqrt(np.mean(after**2))),
        "max_force": float(np.abs(forces).max()),
    }


def summary(times: np.ndarray) -> str:
    """Median, 95th percentile and maximum of the step times, in ms."""
    return (
        f"median {np.median(times) * 1e3:8.3f} ms  p95 {np.percentile(times, 95) * 1e3:8.3f} ms  "
        f"max {times.max() * 1e3:8.2f} ms"
    )


def part_times(controller: Nmpc, repeats: int = 200) -> dict[str, float]:
    """Mean time (s) of each compiled part of a step, called again on its last data."""
    parts = {
        "preparation: end states of the reused intervals": controller.solver.shooting.interval_map,
        "preparation: the first interval and others in turn linearised": controller.solver.shooting.stage_fresh,
        "feedback: u_s, inverse dynamics along the preview": controller._hold_map,
        "preparation: Riccati equation, stages 1..N-1": controller.solver.qp.lq_matrices,
        "feedback: Riccati equation, stage 0": controller.solver.qp.lq_first,
        "feedback: Riccati vectors and forward pass": controller.solver.qp.lq,
        "feedback: tracking QP (DAQP), when a bound is active": controller.solver.qp.qp_tracking,
    }
    means = {}
    for name, call in parts.items():
        if call is None:
            continue
        call()
        start = time.perf_counter()
        for _ in range(repeats):
            call()
        means[name] = (time.perf_counter() - start) / repeats
    return means


def main(argv: list[str] | None = None) -> None:
    """Run the benchmark and print its tables."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=300, help="closed-loop steps per trajectory (default 300)")
    parser.add_argument("--horizon", type=int, default=None, help="NMPC horizon (default: the NMPC's default)")
    parser.add_argument("--trajectory", default="circle_osc", help="trajectory of the timing run")
    parser.add_argument(
        "--quality", nargs="*", default=list(TRAJECTORIES), help="trajectories of the tracking comparison"
    )
    parser.add_argument("--uncompiled-steps", type=int, default=60, help="steps of the uncompiled NMPC (0: skip)")
    parser.add_argument("--interpreted-baseline", action="store_true", help="IPOPT's functions uncompiled")
    parser.add_argument("--no-scenario", action="store_true", help="skip the 20 s scenario")
    args = parser.parse_args(argv)

    plant_step = compiled_plant_step()
    settings = NmpcSettings() if args.horizon is None else NmpcSettings(horizon=args.horizon)
    n = settings.horizon
    uncompiled = NmpcFunctions.build()
    library, message = compile_function(uncompiled.all(), COMPILE_CACHE, LIBRARY_NAME)
    if library is None:
        raise SystemExit(f"error: cannot compile the NMPC functions: {message}")
    compiled = NmpcFunctions.load(str(library))

    def ours() -> Nmpc:
        return Nmpc(settings, functions=compiled)

    start = time.perf_counter()
    derivatives = ResidualFunctions.build(PlatformParameters())
    if not args.interpreted_baseline:
        print("compiling the IPOPT baseline's derivatives (gcc, about 3.5 minutes the first time)...", flush=True)
        baseline_library, message = compile_function(derivatives.all(), COMPILE_CACHE, BASELINE_LIBRARY)
        if baseline_library is None:
            raise SystemExit(f"error: cannot compile the baseline's functions: {message}")
        derivatives = ResidualFunctions.load(str(baseline_library), PlatformParameters())
    ipopt = IpoptNmpc(settings, functions=compiled, derivatives=derivatives)
    print(f"  IPOPT baseline ready in {time.perf_counter() - start:.0f} s", flush=True)

    print(f"machine: {platform.machine()}, {platform.system()}, Python {platform.python_version()}")
    print(f"NMPC per 0.01 s step, N = {n}, trajectory {args.trajectory} from rest at home, {args.steps} steps")
    fast_controller = ours()
    fast = closed_loop(fast_controller, args.trajectory, args.steps, "RTI", plant_step)
    slow = closed_loop(ipopt, args.trajectory, args.steps, "IPOPT", plant_step)
    every = Nmpc(settings.replace(relinearise=n), functions=compiled)
    classic = closed_loop(every, args.trajectory, args.steps, "classic RTI", plant_step)
    print(f"  (a) real-time iteration, compiled   {summary(fast['times'])}   RMS {fast['rms'] * 1e6:9.3f} um")
    print(f"      (a)'s feedback phase alone      {summary(fast['feedback'])}   (the FMU's solve_time)")
    print(f"  (b) Opti + IPOPT to convergence     {summary(slow['times'])}   RMS {slow['rms'] * 1e6:9.3f} um")
    print(f"      every interval relinearised     {summary(classic['times'])}   RMS {classic['rms'] * 1e6:9.3f} um")
    ratio = np.median(slow["times"]) / np.median(fast["times"])
    ratio_feedback = np.median(slow["times"]) / np.median(fast["feedback"])
    print(
        f"  ratio (b) / (a), median: {ratio:.0f} x (with the preparation; {ratio_feedback:.0f} x the feedback alone)"
        f"   (a) median / 10 ms budget: {np.median(fast['times']) / STEP:.3f}"
    )
    iterations = ipopt.solver.iterations
    print(f"  IPOPT iterations per step: median {np.median(iterations):.0f}, max {max(iterations)}")
    print(
        f"  preparation of the first step (when the FMU leaves initialization; not in the steps above): "
        f"(a) {fast['prepare'] * 1e3:.1f} ms, (b) {slow['prepare'] * 1e3:.0f} ms"
    )
    if args.uncompiled_steps:
        interpreted = closed_loop(
            Nmpc(settings, functions=uncompiled), args.trajectory, args.uncompiled_steps, "uncompiled", plant_step
        )
        same = np.median(fast["times"][: args.uncompiled_steps])
        print(
            f"      (a) uncompiled, {args.uncompiled_steps} steps        {summary(interpreted['times'])}   "
            f"{np.median(interpreted['times']) / same:.1f} x (a) over the same steps"
        )

    print("where (a)'s step goes (mean of each compiled part, called again on its last data)")
    for name, seconds in part_times(fast_controller).items():
        print(f"  {name:45s} {seconds * 1e3:7.3f} ms")

    print("tracking: RMS position error after 1 s (a) against (b), and the largest |F|")
    results = {args.trajectory: (fast, slow)}
    for trajectory in args.quality:
        if trajectory not in results:
            fresh = IpoptNmpc(settings, functions=compiled, derivatives=derivatives)
            results[trajectory] = (
                closed_loop(ours(), trajectory, args.steps, "RTI", plant_step),
                closed_loop(fresh, trajectory, args.steps, "IPOPT", plant_step),
            )
        a, b = results[trajectory]
        print(
            f"  {trajectory:11s} (a) {a['rms'] * 1e6:9.3f} um  (b) {b['rms'] * 1e6:9.3f} um  "
            f"(a)/(b) - 1 = {a['rms'] / b['rms'] - 1:+6.1%}   "
            f"max |F| (a) {a['max_force']:5.2f} N (b) {b['max_force']:5.2f} N"
        )

    if not args.no_scenario:
        folder = REPO / "scenarios" / "circle_osc_nmpc"
        native = REPO / "fmus" / "StewartPlatformNative.fmu"
        plants = {"PythonFMU plant": None, "native plant": native if native.exists() else None}
        walls = {}
        for label, plant in plants.items():
            if label != "PythonFMU plant" and plant is None:
                print("whole scenario with the native plant: not built (make fmus builds it where gcc is found)")
                continue
            scenario = load_scenario(folder)
            if plant is not None:
                swap_fmus(scenario, {"platform": plant})
            start = time.perf_counter()
            Master(scenario, progress=False).run()
            walls[label] = wall = time.perf_counter() - start
            print(
                f"whole scenario circle_osc_nmpc (20 s, 2000 steps, three FMUs), {label}: {wall:.2f} s wall, "
                f"{20 / wall:.1f} x real time"
            )
        if len(walls) == 2:
            saved = 1 - walls["native plant"] / walls["PythonFMU plant"]
            print(f"  the native plant takes {saved:.0%} off the wall time")


if __name__ == "__main__":
    main()
