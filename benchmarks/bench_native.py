"""Benchmark: the loops all native (no Python in any FMU) against the same loops on the PythonFMU FMUs.

For reference PID and NMPC scenarios and robustness cases with the Sensors and Disturbance
FMUs, 20 s each: the wall time of the master's ``Master.run`` and of ``stewart-fmu run`` (with
its plots and report), PythonFMU first, then ``--native``, in this process and run; the ratios
are what to read (the machine's speed varies from run to run). Then the NMPC's steps in the
master, in both step orders, as the FMU reports them (``solve_time``, ``preparation_time``):
the PythonFMU NMPC against the native one, the rest of the loop native in both; the largest step
is also given as the largest of each step's least time over the rounds, which a pause of the
machine in one run does not move. Then the floor under ``Master.run``: the same all-native
loops of circle_osc in a plain C host (``tests/c_host/loop_host.c``, no Python in its process),
against ``Master.run`` in turn. Last, the robustness study of the six first cases with the
NMPC and the PID (48 runs, ``stewart-fmu robustness``, one per core at a time), once on the
PythonFMU FMUs and once ``--native`` (``--no-study`` leaves it out: the PythonFMU one takes
minutes).

Usage: ``python benchmarks/bench_native.py [--rounds 2]`` (``make bench`` runs it; needs ``make fmus``).
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd

from stewart_fmu.cosim.master import Master, StoppedRunError
from stewart_fmu.cosim.native_twins import use_native_twins
from stewart_fmu.cosim.ssp import load_scenario
from stewart_fmu.trajectories import TRAJECTORIES

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "tests"))
from loop_host_build import build_loop_host  # noqa: E402  (the tests' builder of the C loop host)

SCENARIOS = (
    "circle_osc_pid",
    "robustness/circle_osc_noise_pid",
    "robustness/circle_osc_push_pid",
    "circle_osc_nmpc",
    "robustness/circle_osc_noise_nmpc",
    "robustness/circle_osc_combined_nmpc",
)


def master_wall(folder: Path, native: bool, rounds: int) -> float:
    """The best of ``rounds`` runs of ``Master.run`` over the scenario's 20 s (s)."""
    best = float("inf")
    for _ in range(rounds):
        scenario = load_scenario(folder)
        if native:
            use_native_twins(scenario)
        start = time.perf_counter()
        try:
            Master(scenario, progress=False).run()
        except StoppedRunError:  # (a case the PID cannot hold ends early: still a fair comparison)
            pass
        best = min(best, time.perf_counter() - start)
    return best


def command_wall(arguments: list[str], native: bool) -> float:
    """One ``stewart-fmu <arguments> [--native] --no-progress`` in a fresh process, from the checkout (s)."""
    command = [sys.executable, "-m", "stewart_fmu.cli", *arguments, "--no-progress", *(["--native"] if native else [])]
    start = time.perf_counter()
    subprocess.run(command, capture_output=True, check=False, cwd=REPO)
    return time.perf_counter() - start


def cli_wall(folder: Path, native: bool, rounds: int) -> float:
    """The best of ``rounds`` runs of ``stewart-fmu run`` in a fresh process, plots and report included (s)."""
    best = float("inf")
    for _ in range(rounds):
        with tempfile.TemporaryDirectory() as out:
            best = min(best, command_wall(["run", str(folder), "--out", out], native))
    return best


STUDY_CASES = ("jacobi", "legs", "noise", "payload", "push", "sine")
"""The robustness study's six first cases: with the NMPC and the PID on four trajectories, 48 runs."""


def study_wall(native: bool) -> tuple[float, int]:
    """``stewart-fmu robustness`` over :data:`STUDY_CASES`, NMPC and PID, in a fresh process: (s, runs made)."""
    with tempfile.TemporaryDirectory() as out:
        choice = [f"--case={case}" for case in STUDY_CASES] + ["--controller=nmpc", "--controller=pid"]
        wall = command_wall(["robustness", "--out", out, *choice], native)
        table = Path(out) / "robustness.csv"
        return wall, len(pd.read_csv(table)) if table.is_file() else 0


def c_loop_wall(controller: str, rounds: int) -> float:
    """The best of ``rounds`` runs of the C loop host over circle_osc's 2000 steps, empty environment (s)."""
    with tempfile.TemporaryDirectory() as folder:
        host, arguments = build_loop_host(Path(folder), REPO / "fmus", 2, windows=False, controller=controller)
        command = [str(host), *arguments, str(list(TRAJECTORIES).index("circle_osc") + 1), "2000"]
        best = float("inf")
        for _ in range(rounds):
            start = time.perf_counter()
            subprocess.run(command, env={}, capture_output=True, check=True)
            best = min(best, time.perf_counter() - start)
    return best


def nmpc_steps(folder: Path, controller: str, algorithm: str) -> np.ndarray:
    """The NMPC's step times (s) in one 20 s run, every other component native: (steps, 2) feedback, whole step."""
    scenario = load_scenario(folder)
    use_native_twins(scenario, keep=["controller"])
    component = next(c for c in scenario.components if c.name == "controller")
    component.source = component.source.with_name(controller)
    frame = Master(scenario, algorithm, progress=False).run()
    feedback = frame["controller.solve_time"].to_numpy()[1:]
    return np.column_stack([feedback, feedback + frame["controller.preparation_time"].to_numpy()[1:]])


def main(argv: list[str] | None = None) -> None:
    """Print the wall times and their ratios."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=2, help="runs of each, the best kept (default 2)")
    parser.add_argument("--no-study", action="store_true", help="leave out the 48-run robustness study")
    args = parser.parse_args(argv)
    if not (REPO / "fmus" / "PIDNative.fmu").is_file():
        print("the native twins are not built: make fmus builds them where gcc is found")
        return
    print("loops, 20 s (2000 steps): PythonFMU FMUs against their native twins (--native), best of", args.rounds)
    for name in SCENARIOS:
        folder = REPO / "scenarios" / name
        python, native = (master_wall(folder, flag, args.rounds) for flag in (False, True))
        python_cli, native_cli = (cli_wall(folder, flag, args.rounds) for flag in (False, True))
        print(
            f"  {name:34s} Master.run {python:6.2f} s -> {native:5.2f} s ({python / native:5.1f} x; native "
            f"{20 / native:6.0f} x real time)   CLI {python_cli:5.2f} s -> {native_cli:5.2f} s "
            f"({python_cli / native_cli:4.1f} x; native {20 / native_cli:4.1f} x real time)"
        )
    print("the floor: circle_osc's all-native loop in a plain C host (no Python) against Master.run, in turn")
    for controller in ("PID", "NMPC"):
        folder = REPO / "scenarios" / f"circle_osc_{controller.lower()}"
        c_host, master = c_loop_wall(controller, args.rounds), master_wall(folder, True, args.rounds)
        print(
            f"  {controller:5s} C host {c_host:5.2f} s ({20 / c_host:4.0f} x real time)   Master.run {master:5.2f} s "
            f"({20 / master:4.0f} x): the master's Python adds {master - c_host:5.2f} s ({master / c_host:.2f} x)"
        )
    print("the NMPC's step in the master, circle_osc_nmpc (ms; the first step apart; whole: with the preparation)")
    for algorithm in ("gauss-seidel", "jacobi"):
        medians = {}
        for controller in ("NMPC.fmu", "NMPCNative.fmu"):
            runs = np.stack(
                [nmpc_steps(REPO / "scenarios" / "circle_osc_nmpc", controller, algorithm) for _ in range(args.rounds)]
            )
            times = runs[0] * 1e3
            feedback, whole = times[1:, 0], times[1:, 1]
            medians[controller] = np.median(whole)
            print(
                f"  {algorithm:12s} {controller:15s} feedback median {np.median(feedback):6.3f} p99 "
                f"{np.percentile(feedback, 99):6.3f} max {feedback.max():6.3f}   whole median {np.median(whole):6.3f} "
                f"p99 {np.percentile(whole, 99):6.3f} max {whole.max():6.3f}   first step {times[0, 0]:6.2f} "
                f"(whole {times[0, 1]:6.2f})"
            )
            # Each step's least time over the runs: a pause of the machine (another process on the core)
            # hits one run, not every run at that step; what is left is the step's own cost.
            least = 1e3 * runs[:, :, 1].min(axis=0)
            print(
                f"  {'':12s} {controller:15s} largest whole step, the least of {args.rounds} runs at each: "
                f"{least.max():6.3f} (step {least.argmax()})"
            )
        ratio = medians["NMPC.fmu"] / medians["NMPCNative.fmu"]
        print(f"  {algorithm:12s} whole step median, PythonFMU / native: {ratio:.1f} x")
    if not args.no_study:
        (python, python_runs), (native, native_runs) = (study_wall(flag) for flag in (False, True))
        print(
            f"the robustness study, {len(STUDY_CASES)} cases, NMPC and PID: PythonFMU {python:.1f} s "
            f"({python_runs} runs), --native {native:.1f} s ({native_runs} runs; {python / native:.1f} x)"
        )


if __name__ == "__main__":
    main()
