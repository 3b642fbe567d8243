"""Memory over instances made and freed: FMUs instantiated, initialized and freed in a loop, as an optimizer would.

For each FMU, after a warm-up, blocks of cycles in one process: the resident memory gained
per cycle and, with ``--trace``, the Python objects kept per cycle (tracemalloc, which makes
a cycle 3 to 40 times slower). Flat memory shows as blocks near zero; a leak as a steady
figure. The FMUs come from ``--fmus`` (``make fmus``)::

    python benchmarks/instance_cycles.py NMPC StewartPlatform --blocks 6 --block 250 --trace
    python benchmarks/instance_cycles.py NMPC --set horizon=2
"""

from __future__ import annotations

import argparse
import gc
import os
import tempfile
import time
import tracemalloc
from pathlib import Path

import fmpy

from stewart_fmu.cosim.host import FmuHost
from stewart_fmu.model.platform import HOME_POSE, StewartPlatformModel
from stewart_fmu.names import LEG_NAMES, POSE_NAMES, REFERENCE_POSE_NAMES


def _inputs(name: str) -> dict[str, float]:
    """Inputs the FMU's first step accepts (the controllers' start values are no reachable pose)."""
    home = dict(zip(POSE_NAMES, HOME_POSE, strict=True))
    if name.startswith("NMPC"):
        return {**{f"{k}_ref": v for k, v in home.items()}, **home}
    if name.startswith("PID"):
        legs = StewartPlatformModel().leg_lengths(HOME_POSE)
        return {**dict(zip(REFERENCE_POSE_NAMES, HOME_POSE, strict=True)), **dict(zip(LEG_NAMES, legs, strict=True))}
    return {}


def _resident() -> int:
    """This process's resident memory (bytes), after a garbage collection."""
    gc.collect()
    return int(Path("/proc/self/statm").read_text().split()[1]) * os.sysconf("SC_PAGE_SIZE")


def _measure(fmu: Path, parameters: dict[str, float], args: argparse.Namespace) -> None:
    inputs = _inputs(fmu.stem)
    with tempfile.TemporaryDirectory(prefix="instance_cycles_") as folder:
        fmpy.extract(str(fmu), folder)

        def cycles(count: int) -> None:
            for _ in range(count):
                host = FmuHost(fmu, "cycle", unzip_dir=folder, logging_on=False)
                if parameters:
                    host.set(**parameters)
                host.initialize(0.0, None, **inputs)
                host.close()

        cycles(args.warm_up)
        if args.trace:
            tracemalloc.start()
        try:
            for block in range(args.blocks):
                resident, traced, start = _resident(), tracemalloc.get_traced_memory()[0], time.perf_counter()
                cycles(args.block)
                seconds = time.perf_counter() - start
                kept = (tracemalloc.get_traced_memory()[0] - traced) / args.block
                objects = f", Python objects {kept:7.1f} B/cycle" if args.trace else ""
                grown = (_resident() - resident) / args.block
                first = args.warm_up + block * args.block
                print(
                    f"  {fmu.stem:16s} cycles {first:5d} to {first + args.block:5d}: resident {grown:7.1f} B/cycle"
                    f"{objects}, {1e3 * seconds / args.block:6.1f} ms/cycle",
                    flush=True,
                )
        finally:
            if args.trace:
                tracemalloc.stop()


def main(argv: list[str] | None = None) -> None:
    """Measure each FMU named (see the module's docstring)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("names", nargs="+", help="FMUs by name (NMPC, StewartPlatform, PID, ...)")
    parser.add_argument("--fmus", type=Path, default=Path("fmus"), help="folder of the built FMUs (default fmus)")
    parser.add_argument("--warm-up", type=int, default=300, help="cycles before the first block (default 300)")
    parser.add_argument("--blocks", type=int, default=5, help="blocks measured (default 5)")
    parser.add_argument("--block", type=int, default=200, help="cycles per block (default 200)")
    parser.add_argument("--trace", action="store_true", help="count the Python objects kept too (slower)")
    parser.add_argument("--set", action="append", default=[], metavar="NAME=VALUE", help="a Real parameter")
    args = parser.parse_args(argv)
    parameters = {}
    for item in args.set:
        name, _, value = item.partition("=")
        parameters[name] = float(value)
    print(f"instantiate, initialize and free, {args.blocks} blocks of {args.block} after {args.warm_up} cycles")
    for name in args.names:
        fmu = args.fmus / f"{name}.fmu"
        if not fmu.is_file():
            raise SystemExit(f"error: {fmu} is not built; run `make fmus`")
        _measure(fmu, parameters, args)


if __name__ == "__main__":
    main()
