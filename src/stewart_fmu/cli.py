"""The ``stewart-fmu`` command line.

Every command exits 0 on success; on bad input it prints one line ``error: ...`` naming the
value and what is allowed, and exits 1.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pandas as pd

from stewart_fmu.errors import StewartError
from stewart_fmu.trajectories import TRAJECTORIES


def _times(duration: float, step: float) -> np.ndarray:
    if not (duration > 0 and step > 0):
        raise StewartError(f"--duration {duration} and --step {step} must both be > 0 s")
    # Integer step count times the step: no accumulated rounding.
    return np.arange(round(duration / step) + 1) * step


def _inverse_dynamics(args: argparse.Namespace) -> None:
    from stewart_fmu.feedforward import feedforward_forces
    from stewart_fmu.model.platform import StewartPlatformModel
    from stewart_fmu.plots import plot_leg_forces
    from stewart_fmu.trajectories import get_trajectory

    trajectory = get_trajectory(args.trajectory)
    frame = feedforward_forces(StewartPlatformModel(), trajectory, _times(args.duration, args.step))
    args.out.mkdir(parents=True, exist_ok=True)
    csv = args.out / f"inverse_dynamics_{trajectory.name}.csv"
    frame.to_csv(csv, index=False)
    png = plot_leg_forces(
        frame,
        args.out / f"inverse_dynamics_{trajectory.name}.png",
        f"Leg forces to follow trajectory {trajectory.title} (inverse dynamics)",
    )
    forces = frame.drop(columns="time").to_numpy()
    print(f"wrote {csv} and {png}: |F| <= {np.abs(forces).max():.3f} N")


def _hold_forces(args: argparse.Namespace) -> None:
    from stewart_fmu.feedforward import hold_forces
    from stewart_fmu.model.platform import HOME_POSE, StewartPlatformModel

    frame = hold_forces(StewartPlatformModel(), HOME_POSE, _times(args.duration, args.step), args.amplitude)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    frame.to_csv(args.out, index=False, float_format="%.10g")
    print(f"wrote {args.out}")


def _plot_plant(args: argparse.Namespace) -> None:
    from stewart_fmu.plots import plot_plant_run

    results = pd.read_csv(args.results)
    if args.inputs is not None:
        inputs = pd.read_csv(args.inputs)
        # The two files print time differently (fmpy accumulates it): match to the nanosecond.
        results["time"], inputs["time"] = results["time"].round(9), inputs["time"].round(9)
        results = results.merge(inputs, on="time", how="left", suffixes=("", ".input"))
    out = args.out or args.results.with_suffix(".png")
    plot_plant_run(results, out, f"StewartPlatform.fmu: {args.results.name}")
    print(f"wrote {out}")


def _build_fmus(args: argparse.Namespace) -> None:
    from stewart_fmu.fmu.build import main as build_main

    if build_main([*args.names, "--out", str(args.out)]) != 0:
        raise StewartError("FMU build failed (see above)")


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``stewart-fmu``."""
    parser = argparse.ArgumentParser(prog="stewart-fmu", description=__doc__.splitlines()[0])
    commands = parser.add_subparsers(dest="command", required=True)

    build = commands.add_parser("build-fmus", help="build the FMUs into fmus/ (what `make fmus` runs)")
    build.add_argument("names", nargs="*", help="FMUs to build (default: all)")
    build.add_argument("--out", type=Path, default=Path("fmus"))
    build.set_defaults(run=_build_fmus)

    inverse = commands.add_parser("inverse-dynamics", help="leg forces that follow a trajectory (CSV + PNG)")
    inverse.add_argument("trajectory", help=f"one of: {', '.join(TRAJECTORIES)}")
    inverse.add_argument("--out", type=Path, default=Path("results"), help="output folder (default: results)")
    inverse.add_argument("--duration", type=float, default=20.0, help="seconds (default 20)")
    inverse.add_argument("--step", type=float, default=0.01, help="sample time in s (default 0.01)")
    inverse.set_defaults(run=_inverse_dynamics)

    hold = commands.add_parser("hold-forces", help="write an input file: static forces at home plus a small sine")
    hold.add_argument("--out", type=Path, required=True, help="CSV file to write")
    hold.add_argument("--duration", type=float, default=2.0, help="seconds (default 2)")
    hold.add_argument("--step", type=float, default=0.01, help="sample time in s (default 0.01)")
    hold.add_argument("--amplitude", type=float, default=0.2, help="sine amplitude in N (default 0.2)")
    hold.set_defaults(run=_hold_forces)

    plot = commands.add_parser("plot-plant", help="plot a StewartPlatform result CSV (for example fmpy's) as PNG")
    plot.add_argument("results", type=Path, help="result CSV with time, x..yaw and L1..L6 columns")
    plot.add_argument("--inputs", type=Path, help="input CSV with the forces F1..F6, to plot as well")
    plot.add_argument("--out", type=Path, help="PNG to write (default: beside the CSV)")
    plot.set_defaults(run=_plot_plant)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run the command line; return the exit status."""
    args = build_parser().parse_args(argv)
    run: Callable[[argparse.Namespace], None] = args.run
    try:
        run(args)
    except (StewartError, OSError, KeyError, ValueError) as error:
        message = str(error).splitlines()[0] if str(error) else type(error).__name__
        print(f"error: {message}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
