"""A long PID closed loop through the project's master: memory and step time stay flat.

Run: ``python benchmarks/long_run.py [--steps 100000]`` after ``make fmus`` (part of
``make bench``). Runs scenarios/circle_pid for ``--steps`` steps without keeping the results
table, and prints the process's resident memory and the mean step time per tenth of the run.
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

from stewart_fmu.cosim.master import Master
from stewart_fmu.cosim.ssp import load_scenario

REPO = Path(__file__).resolve().parents[1]


def resident_mib() -> float:
    """Resident memory of this process (MiB), from /proc."""
    with open("/proc/self/statm") as statm:
        return int(statm.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20


def main() -> None:
    """Run the loop and print one line per tenth."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=100_000)
    args = parser.parse_args()
    scenario = load_scenario(REPO / "scenarios" / "circle_pid")
    block = max(1, args.steps // 10)
    marks = {"time": time.perf_counter()}
    rows = []

    def sample(step: int) -> None:
        if step % block == 0:
            now = time.perf_counter()
            rows.append((step, resident_mib(), (now - marks["time"]) / block * 1e3))
            marks["time"] = now

    Master(scenario, progress=False).run(args.steps * scenario.step_size, keep=False, after_step=sample)
    print(f"circle_pid, {args.steps} steps of {scenario.step_size} s (three FMUs, the master, results not kept)")
    print("   step   resident MiB   mean step (ms) over the last tenth")
    for step, memory, step_time in rows:
        print(f"{step:7d}   {memory:12.1f}   {step_time:8.3f}")
    first, last = rows[0], rows[-1]
    print(
        f"memory {first[1]:.1f} -> {last[1]:.1f} MiB ({last[1] - first[1]:+.1f}); "
        f"step time {first[2]:.3f} -> {last[2]:.3f} ms ({last[2] / first[2]:.2f} x)"
    )


if __name__ == "__main__":
    main()
