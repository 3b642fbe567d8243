"""The NMPC's QPs as generated C with DAQP's sources against CasADi's DAQP plugin (`make bench`).

The QPs are those the Python NMPC solves on the circle with its bounds active (the forces'
range from the start: the range QP; the force change bound: the tracking QP; a soft workspace
bound: the full QP). Each is solved by the plugin and
by the generated solver in turn, both through numpy buffers as in a step: the medians, their
ratio and the largest difference of the answers.
"""

from __future__ import annotations

import argparse
import time

import casadi as ca
import numpy as np
from bench_nmpc import closed_loop, compiled_nmpc_functions, compiled_plant_step

from stewart_fmu.control.buffered import BufferedFunction
from stewart_fmu.control.nmpc import Nmpc
from stewart_fmu.control.nmpc_settings import NmpcSettings
from stewart_fmu.fmu.build import COMPILE_CACHE
from stewart_fmu.native.daqp import DAQP_VERSION, DaqpUnavailableError
from stewart_fmu.native.nmpc_qp import SolvedQp, compile_qps, record_qps

CASES = {
    "nmpc_qp_range": ("qp_range", NmpcSettings(), 60),
    "nmpc_qp_tracking": ("qp_tracking", NmpcSettings(dF_max=1.0), 60),
    "nmpc_qp": ("qp", NmpcSettings(x_max=0.03), 200),
}
"""Per QP, its attribute of the staged QP and the settings and steps of a circle run that needs it."""


def median_wall_time(call: object, rounds: int) -> float:
    """The median wall time of ``call()`` over ``rounds`` calls (s)."""
    times = []
    for _ in range(rounds):
        start = time.perf_counter()
        call()
        times.append(time.perf_counter() - start)
    return float(np.median(times))


def main(argv: list[str] | None = None) -> None:
    """Print the comparison (see the module's docstring)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=20, help="solves of each QP by each solver (default 20)")
    args = parser.parse_args(argv)
    functions = compiled_nmpc_functions()
    plant_step = compiled_plant_step()
    print(f"the NMPC's QPs on the circle: CasADi's DAQP plugin against its generated C with DAQP {DAQP_VERSION}")
    for name, (attribute, settings, steps) in CASES.items():
        controller = Nmpc(settings, functions=functions)
        solved: list[SolvedQp] = []
        record_qps(controller, solved)
        closed_loop(controller, "circle", steps, name, plant_step)
        try:
            qps, why = compile_qps(controller.solver.qp, COMPILE_CACHE)
        except DaqpUnavailableError as error:
            raise SystemExit(f"error: {error}") from error
        if qps is None:
            raise SystemExit(f"error: cannot compile the QPs: {why}")
        generated = BufferedFunction(ca.external(name, str(qps)), densify=False)
        plugin = getattr(controller.solver.qp, attribute)
        mine = [qp for qp in solved if qp.name == name]
        plugin_times, generated_times, worst = [], [], 0.0
        for qp in mine:
            for solver in (plugin, generated):  # each through numpy buffers, as in a step
                for input_name, array in zip(solver.function.name_in(), solver.inputs, strict=True):
                    array[...] = qp.data[input_name]
            plugin_times.append(median_wall_time(plugin, args.rounds))
            generated_times.append(median_wall_time(generated, args.rounds))
            worst = max(worst, float(np.abs(generated.output("x") - qp.x).max()))
        plugin_ms, generated_ms = 1e3 * np.median(plugin_times), 1e3 * np.median(generated_times)
        print(
            f"  {name:17s} {len(mine):4d} QPs ({plugin.function.size1_in('h')} variables, "
            f"{plugin.function.size1_in('a')} rows): plugin {plugin_ms:.3f} ms, generated {generated_ms:.3f} ms "
            f"(plugin / generated {plugin_ms / generated_ms:.2f}), answers at most {worst:.3g} apart"
        )


if __name__ == "__main__":
    main()
