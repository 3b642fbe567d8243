"""Every scenario in libcosim, ecos, OMSimulator and the project's master (Jacobi order): the largest difference.

The NMPC runs with its delay setting for Jacobi order: the ``*_jacobi_nmpc`` robustness
scenarios, in place of the reference NMPC scenarios (whose setting is Gauss-Seidel's).

Run: ``python benchmarks/crosscheck_libcosim.py [--stop-time 20]`` after ``make fmus`` (ecos needs
``libtbb.so.12``: ``apt-get install libtbb12``; OMSimulator is left out where it is not found,
see ``cosim/omsimulator_engine.py``). Prints, per scenario and engine, the largest
absolute difference over every recorded variable and step (the NMPC's wall times left out)
and the engines' wall times.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from stewart_fmu.cosim.ecos_engine import run_ecos
from stewart_fmu.cosim.libcosim_engine import run_libcosim
from stewart_fmu.cosim.master import Master
from stewart_fmu.cosim.omsimulator_engine import omsimulator_executable, run_omsimulator
from stewart_fmu.cosim.ssp import load_scenario
from stewart_fmu.studies.catalogue import WALL_TIME_COLUMNS, scenario_names
from stewart_fmu.studies.robustness import FOLDER

REPO = Path(__file__).resolve().parents[1]


def main() -> None:
    """Run the cross-check and print one line per scenario."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--stop-time", type=float, default=20.0)
    args = parser.parse_args()
    worst = 0.0
    folders = []
    for name in scenario_names():
        trajectory, controller = name.rsplit("_", 1)
        in_jacobi = f"{FOLDER}/{trajectory}_jacobi_{controller}" if controller == "nmpc" else name
        folders.append(REPO / "scenarios" / in_jacobi)
    for folder in folders:
        name = folder.name
        start = time.perf_counter()
        scenario = load_scenario(folder)
        ours = Master(scenario, "jacobi", progress=False).run(args.stop_time)
        master_wall = time.perf_counter() - start
        ours = ours.iloc[1:].reset_index(drop=True)
        columns = [c for c in ours.columns if c not in WALL_TIME_COLUMNS]
        engines = {"libcosim": run_libcosim, "ecos": run_ecos}
        if omsimulator_executable() is not None:
            engines["omsimulator"] = lambda scenario, stop_time, progress: run_omsimulator(scenario, stop_time)
        for engine, run in engines.items():
            start = time.perf_counter()
            theirs = run(scenario, args.stop_time, progress=False)
            wall = time.perf_counter() - start
            difference = float(np.abs(theirs[columns].to_numpy() - ours[columns].to_numpy()).max())
            worst = max(worst, difference)
            print(
                f"{name:18s} max |{engine} - master| = {difference:.3g} over {len(columns)} columns x {len(ours)} "
                f"steps; wall {wall:.1f} s ({engine}), {master_wall:.1f} s (master)",
                flush=True,
            )
    print(f"largest difference over all scenarios: {worst:.3g}")


if __name__ == "__main__":
    main()
