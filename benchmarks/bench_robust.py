"""Robust-control benchmark (`make bench`): the offset-free NMPC against the paper's, in one process.

On the nominal closed loop (the plant's compiled step, from rest at home, each trajectory),
the paper's controller (the bias of eqs. 13-14, no disturbance model) is the baseline and
the offset-free default is compared with it: the time per step (feedback, and with the
preparation) and the RMS position error after 1 s, as ratios. The robustness targets
themselves go through the FMUs: ``stewart-fmu robustness`` (``make robustness``).
"""

from __future__ import annotations

import argparse

import numpy as np
from bench_nmpc import closed_loop, compiled_plant_step

from stewart_fmu.control.nmpc import Nmpc
from stewart_fmu.control.nmpc_functions import LIBRARY_NAME, NmpcFunctions
from stewart_fmu.control.nmpc_settings import NmpcSettings
from stewart_fmu.fmu.build import COMPILE_CACHE
from stewart_fmu.model.compiled import compile_function
from stewart_fmu.trajectories import TRAJECTORIES

PAPER = NmpcSettings(offset_free=False, bias_correction=True)


def main(argv: list[str] | None = None) -> None:
    """Print the comparison (see the module's docstring)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=600, help="closed-loop steps per trajectory (default 600)")
    args = parser.parse_args(argv)
    library, message = compile_function(NmpcFunctions.build().all(), COMPILE_CACHE, LIBRARY_NAME)
    if library is None:
        raise SystemExit(f"error: cannot compile the NMPC functions: {message}")
    functions = NmpcFunctions.load(str(library))
    plant_step = compiled_plant_step()
    print(f"nominal loop, {args.steps} steps per trajectory; baseline: the paper's NMPC (bias, no disturbance model)")
    print(f"  {'trajectory':11s} {'feedback median':>28s} {'with preparation':>28s} {'RMS after 1 s':>30s}")
    feedback_ratios, step_ratios = [], []
    for trajectory in TRAJECTORIES:
        # Interleaved, so that the VM's drift hits both alike.
        paper = closed_loop(Nmpc(PAPER, functions=functions), trajectory, args.steps, "paper", plant_step)
        robust = closed_loop(Nmpc(functions=functions), trajectory, args.steps, "offset-free", plant_step)
        feedback = np.median(robust["feedback"]) / np.median(paper["feedback"])
        step = np.median(robust["times"]) / np.median(paper["times"])
        feedback_ratios.append(feedback)
        step_ratios.append(step)
        print(
            f"  {trajectory:11s} {np.median(robust['feedback']) * 1e3:6.3f} ms ({feedback:5.2f} x paper)"
            f"      {np.median(robust['times']) * 1e3:6.3f} ms ({step:5.2f} x paper)"
            f"      {robust['rms'] * 1e6:7.3f} um ({robust['rms'] / paper['rms']:5.3f} x paper)"
        )
    print(
        f"  median over the trajectories: feedback {np.median(feedback_ratios):.2f} x, "
        f"with the preparation {np.median(step_ratios):.2f} x the paper's NMPC"
    )


if __name__ == "__main__":
    main()
