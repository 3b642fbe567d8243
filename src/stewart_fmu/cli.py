"""The ``stewart-fmu`` command line.

Every command exits 0 on success; on bad input it prints one line ``error: ...`` naming the
value and what is allowed, and exits 1 (a run stopped by SIGINT or SIGTERM: 130 or 143, after
writing what it had computed).
"""

from __future__ import annotations

import argparse
import functools
import math
import shlex
import signal
import sys
import threading
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, NoReturn

import numpy as np
import pandas as pd

from stewart_fmu.errors import ResultsError, StewartError
from stewart_fmu.files import output_folder, refuse_overwriting, write_text_atomically
from stewart_fmu.interrupts import HeldSignals
from stewart_fmu.sweep import SCHEDULER_TIMEOUT_S
from stewart_fmu.trajectories import TRAJECTORIES

if TYPE_CHECKING:  # (the commands import what they run when they run: a fast --help)
    from stewart_fmu.cosim.run_options import RunOptions


MAX_SAMPLES = 10_000_000
"""Most samples a table of forces (inverse-dynamics, hold-forces) may have."""


def _times(duration: float, step: float) -> np.ndarray:
    if not (0 < duration < math.inf and 0 < step < math.inf):
        raise StewartError(f"--duration {duration} and --step {step}; allowed: both > 0 s and finite")
    count = duration / step
    if not count <= MAX_SAMPLES:
        raise StewartError(
            f"--duration {duration:g} s at --step {step:g} s is {count:.3g} samples; allowed at most {MAX_SAMPLES}"
        )
    # Integer step count times the step: no accumulated rounding.
    return np.arange(round(count) + 1) * step


def _inverse_dynamics(args: argparse.Namespace) -> None:
    from stewart_fmu.feedforward import feedforward_forces
    from stewart_fmu.model.platform import StewartPlatformModel
    from stewart_fmu.studies.figures import plot_leg_forces
    from stewart_fmu.trajectories import get_trajectory

    trajectory = get_trajectory(args.trajectory)
    frame = feedforward_forces(StewartPlatformModel(), trajectory, _times(args.duration, args.step))
    args.out.mkdir(parents=True, exist_ok=True)
    csv = args.out / f"inverse_dynamics_{trajectory.name}.csv"
    write_text_atomically(csv, frame.to_csv(index=False))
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
    write_text_atomically(args.out, frame.to_csv(index=False))  # exact: the shortest repr of each number
    print(f"wrote {args.out}")


def _read_csv(path: Path) -> pd.DataFrame:
    """A CSV file as a table; a file that is not one is a :class:`ResultsError` naming it."""
    try:
        return pd.read_csv(path)
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as error:
        raise ResultsError(f"{path}: not a CSV table ({str(error).splitlines()[0]})") from None


def _plot_plant(args: argparse.Namespace) -> None:
    from stewart_fmu.studies.figures import plot_plant_run

    results = _read_csv(args.results)
    if args.inputs is not None:
        inputs = _read_csv(args.inputs)
        # The two files print time differently (fmpy accumulates it): match to the nanosecond.
        results["time"], inputs["time"] = results["time"].round(9), inputs["time"].round(9)
        results = results.merge(inputs, on="time", how="left", suffixes=("", ".input"))
    out = args.out or args.results.with_suffix(".png")
    refuse_overwriting(out, [args.results, *([args.inputs] if args.inputs is not None else [])])
    plot_plant_run(results, out, f"StewartPlatform.fmu: {args.results.name}")
    print(f"wrote {out}")


def _raise_if_received(signals: HeldSignals) -> None:
    """Stop the command as the signal held in ``signals`` asks (KeyboardInterrupt or SIGTERM's unwinding)."""
    if signals.received == signal.SIGINT:
        raise KeyboardInterrupt
    if signals.received:
        raise _Terminated


def _animate(args: argparse.Namespace) -> None:
    # A signal while the libraries load is held, not lost in an import; it stops the next frame.
    with HeldSignals() as signals:
        from stewart_fmu.studies.animation import animate_runs

        runs, folders = {}, [args.run_dir, *([args.compare] if args.compare else [])]
        out = args.out or args.run_dir / "platform.mp4"
        refuse_overwriting(out, [folder / "results.csv" for folder in folders])
        for folder in folders:
            label = folder.resolve().name
            runs[label if label not in runs else f"{label} (2)"] = _read_csv(folder / "results.csv")
        _raise_if_received(signals)
        path, frames = animate_runs(
            runs,
            out,
            progress=not args.no_progress,
            between_frames=lambda: _raise_if_received(signals),
            fps=args.fps,
            speed=args.speed,
            trail=args.trail,
            colour=args.colour,
            duration=args.duration,
        )
    print(f"wrote {path}: {frames} frames at {args.fps:g} frames/s")


def _linearise(args: argparse.Namespace) -> None:
    import dataclasses

    from stewart_fmu.model.linearisation import linearise
    from stewart_fmu.model.parameters import PlatformParameters
    from stewart_fmu.model.platform import HOME_POSE, StewartPlatformModel
    from stewart_fmu.studies.figures import plot_bode

    params = dataclasses.replace(PlatformParameters(), friction=args.friction == "on")
    model = StewartPlatformModel(params)
    pose = HOME_POSE if args.pose is None else np.asarray(args.pose)
    if args.forces == ["static"]:
        forces = None
    elif len(args.forces) == 6:
        try:
            forces = np.array([float(f) for f in args.forces])
        except ValueError:
            raise StewartError(f"--forces {' '.join(args.forces)}; allowed: static, or six forces in N") from None
    else:
        raise StewartError(f"--forces {' '.join(args.forces)}; allowed: static, or six forces in N")
    linear = linearise(model, pose, np.zeros(6) if args.rates is None else args.rates, forces)
    args.out.mkdir(parents=True, exist_ok=True)
    written = linear.save(args.out)
    modes = linear.modes()
    pose_text = ", ".join(f"{v:g}" for v in linear.x0[:6])
    force_text = ", ".join(f"{v:.3g}" for v in linear.u0)
    friction = "on" if model.params.friction else "off"
    where = f"at q = [{pose_text}] (m, rad), F = [{force_text}] N, friction {friction}"
    bode = plot_bode(linear, args.out / "bode.png", f"Leg force to pose, linearised {where}")
    unstable = [m for m in modes if m.unstable]
    print(f"wrote {', '.join(str(p) for p in written)} and {bode}")
    print(
        f"{len(unstable)} unstable modes (growth rates {', '.join(f'{m.eigenvalue.real:.3g}' for m in unstable)} 1/s); "
        f"controllability rank {linear.controllability_rank()} of 12; observability rank with the leg lengths "
        f"measured {linear.observability_rank()} of 12"
    )


def _build_fmus(args: argparse.Namespace) -> None:
    from stewart_fmu.make_fmus import main as build_main

    if build_main([*args.names, "--out", str(args.out)]) != 0:
        raise StewartError("FMU build failed (see above)")


def _init(args: argparse.Namespace) -> None:
    from stewart_fmu.studies.working_folder import init_folder

    def build(fmus: Path) -> None:
        _build_fmus(argparse.Namespace(names=[], out=fmus))

    init_folder(args.folder, build)
    print(
        f"ready: cd {shlex.quote(str(args.folder))} && stewart-fmu run scenarios/circle_osc_nmpc "
        "(then compare, robustness, sweep sweeps/quick.toml)"
    )


def _warn(message: str) -> None:
    print(f"warning: {message}", file=sys.stderr)


def _milli(value: float | None) -> str:
    """A metric in SI as thousandths (mm, ms); ``-`` where there is none (a run shorter than 1 s)."""
    return "-" if value is None else f"{value * 1e3:.3g}"


def _fmu_swaps(args: argparse.Namespace) -> dict[str, Path]:
    """The ``--fmu COMPONENT=FILE`` options as ``{component: path}`` (none for a command without ``--fmu``)."""
    swaps = {}
    for entry in getattr(args, "fmu", None) or []:
        name, _, path = entry.partition("=")
        if not name or not path:
            raise StewartError(f"--fmu {entry}; allowed: COMPONENT=FILE.fmu, for example platform=fmus/Other.fmu")
        swaps[name] = Path(path)
    return swaps


def _add_fmu_option(command: argparse.ArgumentParser) -> None:
    command.add_argument(
        "--fmu", action="append", metavar="COMPONENT=FILE", help="use another FMU for a component (repeatable)"
    )


def _native_notes(scenarios: list[str]) -> None:
    """Warn once of each component of ``scenarios`` that has no native twin (``--native`` runs it as it is)."""
    from stewart_fmu.cosim.native_twins import use_native_twins
    from stewart_fmu.cosim.ssp import load_scenario

    notes = dict.fromkeys(note for folder in scenarios for note in use_native_twins(load_scenario(folder)))
    for note in notes:
        _warn(note)


def _add_native_option(command: argparse.ArgumentParser) -> None:
    command.add_argument(
        "--native",
        action="store_true",
        help="run every component that has a native twin (C, no Python: all of the project's FMUs) on it",
    )


def _run_options(args: argparse.Namespace, engine: str = "master") -> RunOptions:
    """A run's options from the command line."""
    from stewart_fmu.cosim.run_options import RunOptions

    return RunOptions(
        args.stop_time,
        args.algorithm,
        not args.no_progress,
        _warn,
        engine,
        _fmu_swaps(args),
        _settings(args),
        args.native,
    )


def _run(args: argparse.Namespace) -> None:
    from stewart_fmu.cosim.run import METRICS_FILE, RESULTS_FILE, figure_workers, run_scenario_folder, write_report

    out = args.out or Path("results") / args.scenario.resolve().name
    with figure_workers() as workers:  # (leaving it waits for the figures)
        frame, metrics = run_scenario_folder(args.scenario, out, _run_options(args, args.engine), workers)
        report = write_report(out, frame, metrics, workers)
    summary = (
        f"RMS position error after 1 s {_milli(metrics.get('rms_position_error_after_1s_m'))} mm, "
        f"max |F| {metrics.get('max_abs_force_N', float('nan')):.3g} N"
    )
    if "solve_time_median_s" in metrics:
        summary += f", NMPC feedback median {_milli(metrics['solve_time_median_s'])} ms"
    if "step_time_median_s" in metrics:
        summary += f" (with the preparation {_milli(metrics['step_time_median_s'])} ms)"
    print(f"wrote {out / RESULTS_FILE}, {out / METRICS_FILE}, {report} and plots: {summary}")


def _compare(args: argparse.Namespace) -> None:
    from stewart_fmu.studies.comparison import compare

    table = compare(args.scenarios, args.out, _run_options(args), not args.no_movies)
    print(table.to_string(index=False))
    print(f"wrote {args.out / 'comparison.md'}, {args.out / 'comparison.csv'}, {args.out / 'report.html'} and figures")


def _sweep(args: argparse.Namespace) -> None:
    import time

    from stewart_fmu.sweep.check import check_sweep
    from stewart_fmu.sweep.runner import run_sweep, sweep_summary
    from stewart_fmu.sweep.spec import load_sweep

    if args.workers is not None and args.scheduler is not None:
        raise StewartError("--workers and --scheduler exclude each other (the scheduler's cluster has its workers)")
    start = time.perf_counter()
    sweep = check_sweep(load_sweep(args.sweep).with_settings(_settings(args)).natively(args.native))
    if args.native:
        _native_notes(sweep.scenarios)
    out = args.out or Path("results") / "sweeps" / args.sweep.stem
    if not 0 < args.scheduler_timeout < math.inf:
        raise StewartError(f"--scheduler-timeout {args.scheduler_timeout:g} s; allowed: a time > 0 s")
    frame = run_sweep(
        sweep,
        out,
        workers=args.workers,
        scheduler=args.scheduler,
        resume=args.resume,
        keep_results=args.keep_results,
        progress=not args.no_progress,
        scheduler_timeout=args.scheduler_timeout,
    )
    from stewart_fmu.studies.report import sweep_report

    report = sweep_report(out, frame, sweep.parameters)
    print(
        f"wrote {out / 'runs.parquet'}, {out / 'runs.csv'}, {out / 'sweep.json'} and {report}: "
        f"{sweep_summary(frame, time.perf_counter() - start)}"
    )


def _robustness(args: argparse.Namespace) -> None:
    import time

    from stewart_fmu.studies.robustness_report import robustness_sweep, run_robustness
    from stewart_fmu.sweep.check import check_sweep
    from stewart_fmu.sweep.spec import SweepError
    from stewart_fmu.sweep.task import STATUS_COMPLETED

    if args.workers is not None and args.workers < 1:
        raise SweepError(f"--workers {args.workers}; allowed: 1 or more")
    start = time.perf_counter()
    sweep = robustness_sweep(args.scenarios, args.stop_time, args.trajectory, args.case, args.controller)
    if args.set:
        sweep = check_sweep(sweep.with_settings(_settings(args)))
    sweep = sweep.natively(args.native)
    if args.native:
        _native_notes(sweep.scenarios)
    table = run_robustness(
        sweep, args.out, args.workers, args.resume, not args.no_progress, run_figures=args.run_figures
    )
    failed = int((table["run"] != STATUS_COMPLETED).sum())
    elapsed = time.perf_counter() - start
    print(f"{len(table)} runs ({failed} failed) in {elapsed:.0f} s; the table is {args.out / 'robustness.md'}")


def _write_scenarios(args: argparse.Namespace) -> None:
    from stewart_fmu.studies.catalogue import write_scenarios
    from stewart_fmu.studies.robustness import write_robustness_scenarios

    fmus = args.fmus or args.out.resolve().parent / "fmus"
    for path in [*write_scenarios(args.out, fmus), *write_robustness_scenarios(args.out, fmus)]:
        print(f"wrote {path}")
    print(f"their FMUs are expected in {fmus}")
    if not (fmus / "StewartPlatform.fmu").is_file():
        _warn(f"no FMUs in {fmus} yet; build them with `stewart-fmu build-fmus --out {shlex.quote(str(fmus))}`")


def _export_fmu(args: argparse.Namespace) -> None:
    from stewart_fmu.cosim.container import export_container

    out = args.out or Path("fmus") / f"{args.scenario.resolve().name}.fmu"
    print(f"wrote {export_container(args.scenario, out)} (run it with: fmpy simulate {out} --stop-time 20)")


def _export_ssp(args: argparse.Namespace) -> None:
    from stewart_fmu.cosim.ssp_archive import export_ssp

    out = args.out or Path("fmus") / f"{args.scenario.resolve().name}.ssp"
    written = export_ssp(args.scenario, out, _fmu_swaps(args), args.native)
    print(f"wrote {written} (libcosim, ecos, OMSimulator and `stewart-fmu run {out}` open it)")


def _info(args: argparse.Namespace) -> None:
    from stewart_fmu.describe.info import info

    form = "json" if args.json else "markdown" if args.markdown else "text"
    print(info(args.target, form))


def _env(args: argparse.Namespace) -> None:
    from stewart_fmu.fmu.python_env import embedding_environment

    for name, value in embedding_environment().items():
        print(f"export {name}={shlex.quote(value)}")


class UsageError(StewartError):
    """A command line that does not parse (an unknown option, a missing argument, a value of the wrong kind)."""


class _Parser(argparse.ArgumentParser):
    """Argparse, but a mistake is one ``error:`` line and exit status 1 (main prints it), not the usage and 2."""

    def error(self, message: str) -> NoReturn:
        raise UsageError(f"{message} (see {self.prog} --help)")


@functools.cache
def _version() -> str:
    """The installed package's version (read once: each of the 17 parsers' --version asks for it)."""
    try:
        from importlib.metadata import version

        return version("stewart-fmu")
    except Exception:  # noqa: BLE001 - a checkout without metadata
        return "unknown"


def _path(text: str) -> Path:
    """A path as typed, ``~`` expanded (a quoted ``'~'`` too)."""
    return Path(text).expanduser()


def _folder(text: str) -> Path:
    """An output folder: ``~`` expanded, the file system's root refused."""
    try:
        return output_folder(text)
    except StewartError as error:
        raise argparse.ArgumentTypeError(str(error).removeprefix(f"--out {text}: ")) from None


def _file(text: str) -> Path:
    """An output file: ``~`` expanded, a folder refused."""
    path = Path(text).expanduser()
    if path.is_dir():
        raise argparse.ArgumentTypeError(f"{text} is a folder; give the file to write")
    return path


def _add_set_option(command: argparse.ArgumentParser) -> None:
    command.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="COMPONENT.VARIABLE=VALUE",
        help="bind a parameter, typed as its FMU declares it, over the scenario's (repeatable)",
    )


def _settings(args: argparse.Namespace) -> dict[str, str]:
    from stewart_fmu.cosim.overrides import parse_settings

    return parse_settings(args.set)


def _add_run_options(command: argparse.ArgumentParser) -> None:
    from stewart_fmu.cosim.master import ALGORITHMS

    _add_set_option(command)
    _add_native_option(command)
    command.add_argument("--stop-time", type=float, help="stop time in s (default: the scenario's, 20 s)")
    command.add_argument(
        "--algorithm", choices=ALGORITHMS, help="step order of the master (default gauss-seidel; libcosim: jacobi)"
    )
    command.add_argument("--no-progress", action="store_true", help="no progress bar")


def _add_study_commands(commands: argparse._SubParsersAction) -> None:
    """The commands that study runs: animate, linearise, sweep."""
    movie = commands.add_parser("animate", help="a 3-D movie of a run (MP4 or GIF), or of two side by side")
    movie.add_argument(
        "run_dir", type=_path, metavar="RUN_DIR", help="a run's folder (with results.csv), e.g. results/circle_osc_nmpc"
    )
    movie.add_argument("--out", type=_file, help="movie to write, .mp4 or .gif (default: RUN/platform.mp4)")
    movie.add_argument("--compare", type=_path, help="a second run's folder, shown beside the first")
    movie.add_argument("--speed", type=float, default=1.0, help="simulated seconds per second of movie")
    movie.add_argument("--fps", type=float, default=25.0, help="frames per second (default 25)")
    movie.add_argument("--trail", action="store_true", help="draw the reference and the travelled path in 3-D")
    movie.add_argument("--colour", choices=("force", "stroke"), default="force", help="what the legs' colour shows")
    movie.add_argument("--duration", type=float, help="simulated seconds to show (default: the whole run)")
    movie.add_argument("--no-progress", action="store_true", help="no progress bar")
    movie.set_defaults(run=_animate)

    linear = commands.add_parser(
        "linearise", aliases=["linearize"], help="the linear model at an operating point: A, B, C, D, modes, Bode"
    )
    linear.add_argument("--pose", type=float, nargs=6, metavar="Q", help="x y z roll pitch yaw (m, rad; default home)")
    linear.add_argument("--rates", type=float, nargs=6, metavar="QD", help="their rates (m/s, rad/s; default 0)")
    linear.add_argument(
        "--forces", nargs="+", default=["static"], help="static (the forces that hold the pose) or F1 .. F6 (N)"
    )
    linear.add_argument("--friction", choices=("on", "off"), default="on", help="joint friction in the model")
    linear.add_argument("--out", type=_folder, default=Path("results") / "linear", help="output folder")
    linear.set_defaults(run=_linearise)

    sweep = commands.add_parser("sweep", help="run a parameter sweep or Monte Carlo study on Dask (sweeps/*.toml)")
    sweep.add_argument("sweep", type=_path, help="sweep file (TOML), for example sweeps/payload.toml")
    sweep.add_argument("--out", type=_folder, help="output folder (default: results/sweeps/<sweep>)")
    _add_set_option(sweep)
    _add_native_option(sweep)
    sweep.add_argument("--workers", type=int, help="local worker processes (default: one per core)")
    sweep.add_argument("--scheduler", help="address of a running Dask scheduler, for example tcp://host:8786")
    sweep.add_argument(
        "--scheduler-timeout",
        type=float,
        default=SCHEDULER_TIMEOUT_S,
        help=f"seconds to wait for the scheduler to answer (default {SCHEDULER_TIMEOUT_S:g})",
    )
    sweep.add_argument("--resume", action="store_true", help="run only the runs not yet in --out")
    sweep.add_argument("--keep-results", action="store_true", help="keep every run's results.csv (--out/runs/)")
    sweep.add_argument("--no-progress", action="store_true", help="no progress bar")
    sweep.set_defaults(run=_sweep)

    robust = commands.add_parser(
        "robustness",
        help="run the robustness scenarios (payload, push, sine, noise, legs, Jacobi, delay, combined): table, figures",
    )
    robust.add_argument("--scenarios", type=_path, default=Path("scenarios"), help="scenarios folder (its robustness/)")
    robust.add_argument("--out", type=_folder, default=Path("results") / "robustness", help="output folder")
    robust.add_argument("--stop-time", type=float, help="end of every run (s; default the scenarios' 20 s)")
    robust.add_argument("--trajectory", action="append", help="only this trajectory (repeatable)")
    robust.add_argument("--case", action="append", help="only this case (repeatable)")
    robust.add_argument("--controller", action="append", help="only this controller: nmpc, pid, paper (repeatable)")
    _add_set_option(robust)
    _add_native_option(robust)
    robust.add_argument("--workers", type=int, help="local worker processes (default: one per core)")
    robust.add_argument("--resume", action="store_true", help="run only the runs not yet in --out")
    robust.add_argument(
        "--run-figures",
        action="store_true",
        help="also write each run's figures into runs/<run id>/ (about a second a run)",
    )
    robust.add_argument("--no-progress", action="store_true", help="no progress bar")
    robust.set_defaults(run=_robustness)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``stewart-fmu``."""
    parser = _Parser(prog="stewart-fmu", description=__doc__.splitlines()[0])
    parser.add_argument("--version", action="version", version=f"%(prog)s {_version()}")
    commands = parser.add_subparsers(dest="command", required=True)

    build = commands.add_parser("build-fmus", help="build the FMUs into fmus/ (or --out)")
    build.add_argument("names", nargs="*", help="FMUs to build (default: all)")
    build.add_argument("--out", type=_folder, default=Path("fmus"))
    build.set_defaults(run=_build_fmus)

    inverse = commands.add_parser("inverse-dynamics", help="leg forces that follow a trajectory (CSV + PNG)")
    inverse.add_argument("trajectory", help=f"one of: {', '.join(TRAJECTORIES)}")
    inverse.add_argument("--out", type=_folder, default=Path("results"), help="output folder (default: results)")
    inverse.add_argument("--duration", type=float, default=20.0, help="seconds (default 20)")
    inverse.add_argument("--step", type=float, default=0.01, help="sample time in s (default 0.01)")
    inverse.set_defaults(run=_inverse_dynamics)

    hold = commands.add_parser("hold-forces", help="write an input file: static forces at home plus a small sine")
    hold.add_argument("--out", type=_file, required=True, help="CSV file to write")
    hold.add_argument("--duration", type=float, default=2.0, help="seconds (default 2)")
    hold.add_argument("--step", type=float, default=0.01, help="sample time in s (default 0.01)")
    hold.add_argument("--amplitude", type=float, default=0.2, help="sine amplitude in N (default 0.2)")
    hold.set_defaults(run=_hold_forces)

    plot = commands.add_parser("plot-plant", help="plot a StewartPlatform result CSV (for example fmpy's) as PNG")
    plot.add_argument("results", type=_path, help="result CSV with time, x..yaw and L1..L6 columns")
    plot.add_argument("--inputs", type=_path, help="input CSV with the forces F1..F6, to plot as well")
    plot.add_argument("--out", type=_file, help="PNG to write (default: beside the CSV)")
    plot.set_defaults(run=_plot_plant)

    from stewart_fmu.cosim.engines import ENGINES

    run = commands.add_parser("run", help="run a scenario with the project's master: results.csv, metrics.json, PNGs")
    run.add_argument(
        "scenario", type=_path, help="scenario folder or .ssp archive, for example scenarios/circle_osc_nmpc"
    )
    run.add_argument("--out", type=_folder, help="output folder (default: results/<scenario>)")
    run.add_argument(
        "--engine",
        choices=list(ENGINES),
        default="master",
        help="co-simulation engine: " + "; ".join(f"{e.name}: {e.description}" for e in ENGINES.values()),
    )
    _add_fmu_option(run)
    _add_run_options(run)
    run.set_defaults(run=_run)

    comparison = commands.add_parser("compare", help="run all eight scenarios: NMPC against PID table and figures")
    comparison.add_argument("--scenarios", type=_path, default=Path("scenarios"), help="folder of the scenarios")
    comparison.add_argument("--out", type=_folder, default=Path("results"), help="output folder (default: results)")
    comparison.add_argument("--no-movies", action="store_true", help="no movie per trajectory (compare_<t>.mp4)")
    _add_run_options(comparison)
    comparison.set_defaults(run=_compare)

    scenarios = commands.add_parser("write-scenarios", help="(re)write the eight reference scenarios' SSD files")
    scenarios.add_argument("--out", type=_folder, default=Path("scenarios"))
    scenarios.add_argument("--fmus", type=_path, help="folder of the FMUs (default: fmus beside --out)")

    init = commands.add_parser("init", help="a working folder: the FMUs built, scenarios, sweeps and sample inputs")
    init.add_argument("folder", type=_folder, help="folder to make (it must not hold fmus, scenarios, ...)")
    init.set_defaults(run=_init)
    scenarios.set_defaults(run=_write_scenarios)

    export = commands.add_parser("export-fmu", help="write a whole scenario as one FMU (fmpy's container FMU)")
    export.add_argument("scenario", type=_path, help="scenario folder")
    export.add_argument("--out", type=_file, help="FMU to write (default: fmus/<scenario>.fmu)")
    export.set_defaults(run=_export_fmu)

    ssp = commands.add_parser("export-ssp", help="write a scenario as one .ssp archive (the SSD and its FMUs)")
    ssp.add_argument("scenario", type=_path, help="scenario folder")
    ssp.add_argument("--out", type=_file, help="archive to write (default: fmus/<scenario>.ssp)")
    _add_fmu_option(ssp)
    _add_native_option(ssp)
    ssp.set_defaults(run=_export_ssp)

    _add_study_commands(commands)

    info = commands.add_parser("info", help="list an FMU's variables, or a scenario's components and wiring")
    info.add_argument("target", type=_path, help="an .fmu file, a scenario folder or an .ssp archive")
    form = info.add_mutually_exclusive_group()
    form.add_argument("--json", action="store_true", help="as JSON")
    form.add_argument("--markdown", action="store_true", help="as Markdown tables")
    info.set_defaults(run=_info)

    env = commands.add_parser("env", help="print the environment a non-Python host needs to run the FMUs")
    env.set_defaults(run=_env)
    for command in {id(c): c for c in commands.choices.values()}.values():  # (an alias shares its parser)
        command.add_argument("--version", action="version", version=f"%(prog)s {_version()}")
    return parser


class _Terminated(BaseException):
    """SIGTERM outside a run (which stops between steps itself): unwinds like Ctrl-C, leaving no half-written file."""


def _terminate(number: int, frame: object) -> None:
    raise _Terminated


def main(argv: list[str] | None = None) -> int:
    """Run the command line; return the exit status."""
    previous = (
        signal.signal(signal.SIGTERM, _terminate) if threading.current_thread() is threading.main_thread() else None
    )
    try:
        args = build_parser().parse_args(argv)
        run: Callable[[argparse.Namespace], None] = args.run
        run(args)
    except (StewartError, OSError) as error:  # the user's input or files; anything else is a bug: its traceback shows
        message = str(error).splitlines()[0] if str(error) else type(error).__name__
        print(f"error: {message}", file=sys.stderr)
        return getattr(error, "exit_status", 1)  # an interrupted run: 128 + the signal
    except KeyboardInterrupt:
        print("error: interrupted by SIGINT", file=sys.stderr)
        return 128 + signal.SIGINT
    except _Terminated:
        print("error: interrupted by SIGTERM", file=sys.stderr)
        return 128 + signal.SIGTERM
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
