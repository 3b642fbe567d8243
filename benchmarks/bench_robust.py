"""Robust-control benchmark (`make bench`): the NMPC with its estimator against the paper's, in one process.

On the nominal closed loop (the plant's compiled step, from rest at home, each trajectory),
the paper's controller (the bias of eqs. 13-14, no estimator, no delay search) is the baseline
and the default (the Kalman filter and the loop-delay search) is compared with it: the time
per step (feedback, and with the preparation) and the RMS position error after 1 s, as
ratios. Then the parts the estimator and the delay search add, each as a share of the
default's median step. The robustness targets themselves go through the FMUs:
``stewart-fmu robustness`` (``make robustness``).
"""

from __future__ import annotations

import argparse
import timeit

import numpy as np
from bench_nmpc import closed_loop, compiled_nmpc_functions, compiled_plant_step

from stewart_fmu.control import kalman
from stewart_fmu.control.nmpc import Nmpc
from stewart_fmu.control.nmpc_functions import NmpcFunctions
from stewart_fmu.control.nmpc_settings import NmpcSettings
from stewart_fmu.trajectories import TRAJECTORIES

PAPER = NmpcSettings(offset_free=False, bias_correction=True)
TRAJECTORIES_LAST = list(TRAJECTORIES)[-1]


def main(argv: list[str] | None = None) -> None:
    """Print the comparison (see the module's docstring)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=300, help="closed-loop steps per run (default 300)")
    parser.add_argument("--rounds", type=int, default=5, help="runs of each controller per trajectory (default 5)")
    args = parser.parse_args(argv)
    functions = compiled_nmpc_functions()
    plant_step = compiled_plant_step()
    print(
        f"nominal loop, {args.rounds} runs of {args.steps} steps of each controller per trajectory, alternating; "
        "baseline: the paper's NMPC (bias, no disturbance model); times: the median of the runs' medians"
    )
    print(f"  {'trajectory':11s} {'feedback median':>28s} {'with preparation':>28s} {'RMS after 1 s':>30s}")
    feedback_ratios, step_ratios = [], []
    for trajectory in TRAJECTORIES:
        runs: dict[str, list[dict]] = {"paper": [], "offset-free": []}
        for round_ in range(args.rounds):  # alternating, so that the VM's drift hits both alike
            order = ("paper", "offset-free") if round_ % 2 == 0 else ("offset-free", "paper")
            for name in order:
                settings = PAPER if name == "paper" else NmpcSettings()
                runs[name].append(
                    closed_loop(Nmpc(settings, functions=functions), trajectory, args.steps, name, plant_step)
                )

        def median_of(name: str, key: str, runs: dict[str, list[dict]] = runs) -> float:
            return float(np.median([np.median(run[key]) for run in runs[name]]))

        feedback = median_of("offset-free", "feedback") / median_of("paper", "feedback")
        step = median_of("offset-free", "times") / median_of("paper", "times")
        rms = runs["offset-free"][0]["rms"] / runs["paper"][0]["rms"]
        feedback_ratios.append(feedback)
        step_ratios.append(step)
        print(
            f"  {trajectory:11s} {median_of('offset-free', 'feedback') * 1e3:6.3f} ms ({feedback:5.2f} x paper)"
            f"      {median_of('offset-free', 'times') * 1e3:6.3f} ms ({step:5.2f} x paper)"
            f"      {runs['offset-free'][0]['rms'] * 1e6:7.3f} um ({rms:5.3f} x paper)"
        )
    print(
        f"  median over the trajectories: feedback {np.median(feedback_ratios):.2f} x, "
        f"with the preparation {np.median(step_ratios):.2f} x the paper's NMPC"
    )
    step = float(np.median([np.median(run["times"]) for run in runs["offset-free"]]))
    print(
        f"what the estimator and the delay search add per step (mean of 2000 calls on the data of a running "
        f"loop), as a share of the default's median step ({step * 1e3:.3f} ms, {TRAJECTORIES_LAST})"
    )
    for name, seconds in added_parts(functions, plant_step).items():
        print(f"  {name:70s} {seconds * 1e6:7.1f} us  {seconds / step:6.1%}")


def added_parts(functions: NmpcFunctions, plant_step: object) -> dict[str, float]:
    """Wall time of each part the estimator and the delay search add, after 50 steps of trajectory II."""
    controller = Nmpc(functions=functions)
    closed_loop(controller, "circle_osc", 50, "parts", plant_step)
    memory = controller.memory
    state, force = memory.states[0].copy(), memory.previous_force
    settings = controller.settings
    calls = 2000

    def per_call(action) -> float:
        return timeit.timeit(action, number=calls) / calls

    def learn() -> None:
        memory.gain, memory.hypothesis_predictions = gain, predictions  # (as the preparation left them)
        controller._learn(state)

    controller.prepare_next()
    saved = controller.snapshot()
    gain, predictions = memory.gain, memory.hypothesis_predictions
    transition = kalman.transition(memory.predicted_transition, memory.predicted_sensitivity, settings.sample_time)
    noise = kalman.measurement_noise(settings, None)
    parts = {
        "feedback: the filter's update, the delay hypotheses scored": per_call(learn),
        "feedback, a loop delay of 1: the estimate propagated (one RK4 interval)": per_call(
            lambda: controller._one_interval(state, force, memory.disturbance)
        ),
        "preparation: the filter's gain and covariance for the next measurement": per_call(
            lambda: kalman.prepare_update(memory.covariance, transition, controller._process_noise, noise)
        ),
        "preparation: each delay hypothesis's prediction (6 RK4 intervals)": per_call(
            lambda: controller._delay_search.predict(memory, controller.problem.model_vector, settings.sample_time)
        ),
        "preparation: the pseudo-inverse of the prediction's sensitivity": per_call(
            lambda: np.linalg.pinv(memory.predicted_sensitivity)
        ),
    }
    controller.restore(saved)
    return parts


if __name__ == "__main__":
    main()
