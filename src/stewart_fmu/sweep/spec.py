"""A sweep file (TOML) read and resolved into the list of runs it asks for.

::

    [sweep]
    scenarios = ["../scenarios/circle_nmpc", "../scenarios/circle_pid"]  # relative to this file
    stop_time = 20.0            # s, optional (the scenarios' own by default)
    combine = "product"         # how the grids combine: "product" or "zip"
    samples = 200               # random draws (with [random])
    seed = 1

    [grid]                      # component.variable = a list, or {linspace = [start, stop, count]}
    "platform.m_platform" = {linspace = [1.5, 2.25, 4]}

    [random]                    # component.variable = {uniform = [low, high]}, {normal = [mean, sd]},
    "platform.mu_p" = {normal = [0.5, 0.05]}   # or {lognormal = [mu, sigma]} (of the log)

Every run is one base scenario with one point of the grid (and one random draw); the runs
are the same, in the same order, for the same file and seed. Each run has an id made from
its scenario and values, so a resumed sweep recognises the runs it has already.
"""

from __future__ import annotations

import dataclasses
import hashlib
import itertools
import json
import math
import tomllib
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from stewart_fmu.errors import StewartError

_DISTRIBUTIONS = ("uniform", "normal", "lognormal")
_COMBINE = ("product", "zip")
MAX_RUNS = 100_000
"""Most runs a sweep file may ask for unless it raises ``sweep.max_runs`` (they are listed in memory first)."""


class SweepError(StewartError):
    """A sweep file that cannot be run (the message names the entry and what is allowed)."""


@dataclass(frozen=True)
class Run:
    """One run of a sweep: a base scenario and the parameter values bound on top of its own."""

    scenario: str
    """The scenario folder (absolute)."""
    values: tuple[tuple[str, Any], ...]
    """``(component.variable, value)`` pairs."""
    index: int
    """Its place in the sweep (0 ..)."""
    native: bool = False
    """Whether every component with a native twin runs the twin (``--native``)."""

    @property
    def run_id(self) -> str:
        """An id from the scenario's folder and the values: the same run has the same id in every sweep.

        The folder's whole path counts, so two scenarios of one name in different folders are
        two runs; the name leads the id to make it readable.
        """
        described = [self.scenario, [[k, v] for k, v in self.values], *(["native"] if self.native else [])]
        text = json.dumps(described, sort_keys=True)
        return f"{Path(self.scenario).name}-{hashlib.sha256(text.encode()).hexdigest()[:16]}"


@dataclass
class Sweep:
    """A resolved sweep file."""

    path: Path
    scenarios: list[str]
    grid: dict[str, list[Any]]
    random: dict[str, tuple[str, float, float]]
    combine: str = "product"
    samples: int = 0
    seed: int = 0
    stop_time: float | None = None
    runs: list[Run] = field(default_factory=list)
    fixed: dict[str, str] = field(default_factory=dict)
    """``component.variable`` -> value text set in every run (``--set``), typed by :func:`check_sweep`."""
    native: bool = False
    """Whether every run runs the native twins (``--native``)."""
    cost: Callable[[Run], float] | None = None
    """A run's expected wall time relative to the others' (any unit), where they differ: the
    costliest are handed out first, so that no worker is left with a long run at the end."""

    @property
    def parameters(self) -> list[str]:
        """Every varied ``component.variable``, grid first."""
        return [*self.grid, *(name for name in self.random if name not in self.grid)]

    def with_settings(self, settings: dict[str, str]) -> Sweep:
        """The sweep with ``settings`` (``--set``) bound in every run.

        Raises
        ------
        SweepError
            A setting names a parameter the sweep varies.

        """
        varied = sorted(set(settings) & set(self.parameters))
        if varied:
            raise SweepError(f"--set {varied[0]}: the sweep varies it; set only what it does not vary")
        sweep = dataclasses.replace(self, fixed={**self.fixed, **settings})
        sweep.runs = sweep_runs(sweep)
        return sweep

    def natively(self, native: bool = True) -> Sweep:
        """The sweep with every run on the native twins (``--native``), or as it is."""
        if not native:
            return self
        sweep = dataclasses.replace(self, native=True)
        sweep.runs = [dataclasses.replace(run, native=True) for run in self.runs]  # (typed already, if they were)
        return sweep

    def description(self) -> dict[str, Any]:
        """The sweep as resolved, for ``sweep.json``."""
        return {
            "file": str(self.path),
            "scenarios": self.scenarios,
            "grid": self.grid,
            "random": {k: {"distribution": d, "parameters": [a, b]} for k, (d, a, b) in self.random.items()},
            "combine": self.combine,
            "samples": self.samples,
            "seed": self.seed,
            "stop_time_s": self.stop_time,
            "set": self.fixed,
            "native": self.native,
            "runs": len(self.runs),
        }


def _name(key: str) -> str:
    if key.count(".") != 1 or not all(key.split(".")):
        raise SweepError(
            f"{key!r} is not a parameter name; allowed: component.variable, for example platform.m_platform"
        )
    return key


def _finite(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)


def _grid_values(key: str, entry: Any, max_runs: int) -> list[Any]:
    if isinstance(entry, dict):
        if set(entry) != {"linspace"}:
            raise SweepError(f"grid {key}: {sorted(entry)} is unknown; allowed: a list of values or {{linspace = ...}}")
        spec = entry["linspace"]
        if not (
            isinstance(spec, list) and len(spec) == 3 and isinstance(spec[2], int) and not isinstance(spec[2], bool)
        ):
            raise SweepError(f"grid {key}: linspace = {spec!r}; allowed: [start, stop, count]")
        if not (_finite(spec[0]) and _finite(spec[1])):
            raise SweepError(f"grid {key}: linspace = {spec!r}; allowed: a finite start and stop")
        if not 1 <= spec[2] <= max_runs:
            raise SweepError(f"grid {key}: linspace count = {spec[2]}; allowed: 1 to {max_runs} (sweep.max_runs)")
        return [float(v) for v in np.linspace(float(spec[0]), float(spec[1]), spec[2])]
    if not isinstance(entry, list):
        raise SweepError(f"grid {key}: {entry!r} is neither a list of values nor {{linspace = [start, stop, count]}}")
    if not entry:
        raise SweepError(f"grid {key}: the list of values is empty; give at least one")
    return list(entry)


def _distribution(key: str, entry: Any) -> tuple[str, float, float]:
    if not (isinstance(entry, dict) and len(entry) == 1 and next(iter(entry)) in _DISTRIBUTIONS):
        raise SweepError(
            f"random {key}: {entry!r}; allowed: {{uniform = [low, high]}}, {{normal = [mean, sd]}}, "
            "{lognormal = [mu, sigma]}"
        )
    kind, spec = next(iter(entry.items()))
    if not (isinstance(spec, list) and len(spec) == 2 and all(_finite(v) for v in spec)):
        raise SweepError(f"random {key}: {kind} = {spec!r}; allowed: two finite numbers")
    a, b = float(spec[0]), float(spec[1])
    if kind == "uniform" and not a < b:
        raise SweepError(f"random {key}: uniform = [{a:g}, {b:g}] needs low < high")
    if kind != "uniform" and not b >= 0:
        raise SweepError(f"random {key}: {kind} spread {b:g} is negative; allowed: >= 0")
    return kind, a, b


def _draw(generator: np.random.Generator, kind: str, a: float, b: float) -> float:
    if kind == "uniform":
        return float(generator.uniform(a, b))
    if kind == "normal":
        return float(generator.normal(a, b))
    return float(generator.lognormal(a, b))


def load_sweep(path: Path | str) -> Sweep:
    """Read and resolve a sweep file (scenario folders relative to it).

    Raises
    ------
    SweepError
        Not TOML, an unknown key, an empty grid, a negative sample count, a missing scenario.

    """
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError) as error:
        raise SweepError(f"{path}: cannot read it ({error})") from None
    except tomllib.TOMLDecodeError as error:
        raise SweepError(f"{path}: not TOML ({error})") from None
    unknown = set(data) - {"sweep", "grid", "random"}
    if unknown:
        raise SweepError(f"{path}: [{sorted(unknown)[0]}] is unknown; allowed: [sweep], [grid], [random]")
    head = data.get("sweep", {})
    allowed = ("scenarios", "stop_time", "combine", "samples", "seed", "max_runs")
    unknown = set(head) - set(allowed)
    if unknown:
        raise SweepError(f"{path}: sweep.{sorted(unknown)[0]} is unknown; allowed: {', '.join(allowed)}")
    max_runs = head.get("max_runs", MAX_RUNS)
    if not isinstance(max_runs, int) or isinstance(max_runs, bool) or max_runs < 1:
        raise SweepError(f"{path}: sweep.max_runs = {max_runs!r}; allowed: a whole number >= 1")
    scenarios = head.get("scenarios")
    if not (isinstance(scenarios, list) and scenarios and all(isinstance(s, str) for s in scenarios)):
        raise SweepError(f"{path}: sweep.scenarios must list at least one scenario folder")
    folders = []
    for scenario in scenarios:
        folder = (path.parent / scenario).resolve()
        if not (folder / "SystemStructure.ssd").is_file():
            raise SweepError(f"{path}: scenario {scenario!r} not found ({folder} has no SystemStructure.ssd)")
        folders.append(str(folder))
    combine = head.get("combine", "product")
    if combine not in _COMBINE:
        raise SweepError(f"{path}: sweep.combine = {combine!r}; allowed: {', '.join(_COMBINE)}")
    samples = head.get("samples", 0)
    if not isinstance(samples, int) or isinstance(samples, bool) or samples < 0:
        raise SweepError(f"{path}: sweep.samples = {samples!r}; allowed: a whole number >= 0")
    seed = head.get("seed", 0)
    if not isinstance(seed, int) or isinstance(seed, bool) or seed < 0:
        raise SweepError(f"{path}: sweep.seed = {seed!r}; allowed: a whole number >= 0")
    stop_time = head.get("stop_time")
    if stop_time is not None and not (isinstance(stop_time, int | float) and 0 < stop_time < float("inf")):
        raise SweepError(f"{path}: sweep.stop_time = {stop_time!r}; allowed: a number of seconds > 0")
    grid = {_name(k): _grid_values(k, v, max_runs) for k, v in data.get("grid", {}).items()}
    random = {_name(k): _distribution(k, v) for k, v in data.get("random", {}).items()}
    if random and samples == 0:
        raise SweepError(f"{path}: [random] needs sweep.samples >= 1 (how many draws)")
    if combine == "zip" and len({len(v) for v in grid.values()}) > 1:
        lengths = ", ".join(f"{k}: {len(v)}" for k, v in grid.items())
        raise SweepError(f"{path}: combine = 'zip' needs grids of one length ({lengths})")
    points = (len(next(iter(grid.values()))) if grid else 1) if combine == "zip" else math.prod(map(len, grid.values()))
    count = len(folders) * points * max(samples, 1)
    if count > max_runs:
        raise SweepError(
            f"{path}: asks for {count} runs ({len(folders)} scenarios x {points} grid points x "
            f"{max(samples, 1)} draws); allowed at most {max_runs}: raise sweep.max_runs to run more"
        )
    sweep = Sweep(path, folders, grid, random, combine, samples, seed, None if stop_time is None else float(stop_time))
    sweep.runs = sweep_runs(sweep)
    return sweep


def sweep_runs(sweep: Sweep) -> list[Run]:
    """The runs of a resolved sweep: every scenario with every grid point and random draw, in a fixed order."""
    names = list(sweep.grid)
    columns = [sweep.grid[n] for n in names]
    points = list(zip(*columns, strict=True)) if sweep.combine == "zip" and names else list(itertools.product(*columns))
    generator = np.random.default_rng(sweep.seed)
    draws = [{name: _draw(generator, *spec) for name, spec in sweep.random.items()} for _ in range(sweep.samples)] or [
        {}
    ]
    runs = []
    for scenario in sweep.scenarios:  # the same draws for every scenario: NMPC and PID side by side
        for point in points:
            for draw in draws:
                values = {**sweep.fixed, **dict(zip(names, point, strict=True)), **draw}
                runs.append(Run(scenario, tuple(values.items()), len(runs), sweep.native))
    seen: dict[str, Run] = {}
    for run in runs:  # one row file per run id: a repeated run would overwrite another's
        if run.run_id in seen:
            values = ", ".join(f"{k} = {v!r}" for k, v in run.values) or "no values"
            raise SweepError(
                f"{sweep.path}: runs {seen[run.run_id].index + 1} and {run.index + 1} are the same run "
                f"({run.scenario} with {values}); list each scenario and grid value once"
            )
        seen[run.run_id] = run
    return runs
