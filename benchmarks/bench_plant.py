"""Plant benchmark (`make bench`): cost per 0.01 s step, core object and FMU through fmpy.

Prints absolute times and ratios to baselines run in the same process (absolute times on
shared machines drift; the ratios are the figures to compare):
- model evaluation: one ODE right-hand side ``x' = f(x, F)`` is the unit everything is
  measured in (an RK4 step of 4 substeps costs 16 of them);
- core ``Plant.step`` against the 16 ODE evaluations it needs (Python overhead);
- the compiled step (generated C, as shipped in the FMU) against the uncompiled one;
- the FMU through fmpy against the core plant;
- the native plant FMU, through fmpy and its ``fmi2DoStep`` alone from C (``native_step.c``);
- each against the 10 ms real-time budget of a 100 Hz loop.
"""

from __future__ import annotations

import platform
import statistics
import subprocess
import tempfile
import time
import zipfile
from collections.abc import Callable
from pathlib import Path

import fmpy
import numpy as np
from fmpy import read_model_description

from stewart_fmu.cosim.host import FmuHost
from stewart_fmu.fmu.build import COMPILE_CACHE
from stewart_fmu.model.compiled import c_compiler
from stewart_fmu.model.plant import SUBSTEPS, Plant, compile_step, load_step
from stewart_fmu.model.platform import HOME_POSE, StewartPlatformModel
from stewart_fmu.names import FORCE_NAMES, POSE_NAMES

REPO = Path(__file__).resolve().parents[1]


def per_call(
    action: Callable[[int], None] | None,
    repeats: int,
    rounds: int = 5,
    setup: Callable[[], Callable[[int], None]] | None = None,
) -> float:
    """Median over ``rounds`` of the mean time of ``repeats`` calls (s).

    ``setup``, when given, makes a fresh ``action`` before each round, untimed (the open-loop
    plant drifts out of its stroke in a few seconds, so each round starts again at home).
    """
    results = []
    for _ in range(rounds):
        if setup is not None:
            action = setup()
        start = time.perf_counter()
        for k in range(repeats):
            action(k)
        results.append((time.perf_counter() - start) / repeats)
    return statistics.median(results)


def forces_at(k: int, hold: np.ndarray) -> np.ndarray:
    return hold + 0.2 * np.sin(2 * np.pi * k * 0.01 + np.arange(6))


def main() -> None:
    model = StewartPlatformModel()
    f = model.functions
    hold = model.static_forces(HOME_POSE)
    x = np.concatenate([HOME_POSE, np.full(6, 0.01)])
    q, qd = x[:6], x[6:]

    ode = per_call(lambda k: f.ode(x, hold, model.p), 2000)
    mass = per_call(lambda k: f.mass_matrix(q, model.p), 2000)
    fdyn = per_call(lambda k: f.forward_dynamics(q, qd, hold, np.zeros(6), model.p), 2000)
    ik = per_call(lambda k: f.leg_lengths(q, model.p), 2000)

    def core_run() -> Callable[[int], None]:
        plant = Plant(model)
        return lambda k: plant.step(forces_at(k, hold), 0.01)

    core = per_call(None, 150, rounds=3, setup=core_run)

    library, message = compile_step(f, COMPILE_CACHE)
    compiled = None
    if library is not None:
        step_function = load_step(library)

        def compiled_run() -> Callable[[int], None]:
            plant = Plant(model, step_function=step_function)
            return lambda k: plant.step(forces_at(k, hold), 0.01)

        compiled = per_call(None, 150, rounds=3, setup=compiled_run)

    fmu_path = REPO / "fmus" / "StewartPlatform.fmu"
    if not fmu_path.exists():
        raise SystemExit(f"error: {fmu_path} not found; run `make fmus` first")
    hosts: list[FmuHost] = []

    def fmu_run(path: Path = fmu_path) -> Callable[[int], None]:
        if hosts:
            hosts.pop().close()
        host = FmuHost(path, f"bench_{path.stem}")
        hosts.append(host)
        host.initialize()
        inputs = [host.variables[name].valueReference for name in FORCE_NAMES]
        outputs = [host.variables[name].valueReference for name in POSE_NAMES]

        def fmu_step(k: int) -> None:
            host.slave.setReal(inputs, list(forces_at(k, hold)))
            host.slave.doStep(k * 0.01, 0.01)
            host.slave.getReal(outputs)

        return fmu_step

    fmu = per_call(None, 150, rounds=3, setup=fmu_run)
    hosts.pop().close()
    native_path = REPO / "fmus" / "StewartPlatformNative.fmu"
    native = None
    if native_path.exists():
        native = per_call(None, 150, rounds=3, setup=lambda: fmu_run(native_path))
        hosts.pop().close()

    native_c = native_step_in_c(native_path, hold) if native_path.exists() else None

    stage_evals = 4 * SUBSTEPS
    print(f"machine: {platform.processor() or platform.machine()}, Python {platform.python_version()}")
    print("model evaluation (CasADi SX virtual machine)")
    print(f"  ODE right-hand side f(x, F)   {ode * 1e6:8.1f} us   1.00 (baseline)")
    print(f"  forward dynamics q''          {fdyn * 1e6:8.1f} us   {fdyn / ode:.2f}")
    print(f"  mass matrix M(q)              {mass * 1e6:8.1f} us   {mass / ode:.2f}")
    print(f"  inverse kinematics L(q)       {ik * 1e6:8.1f} us   {ik / ode:.2f}")
    print("plant, per 0.01 s step")
    print(
        f"  core Plant.step               {core * 1e3:8.3f} ms   {core / ode:.1f} ODE evaluations "
        f"(RK4 needs {stage_evals}); {core / 0.01:.2f} of real time"
    )
    if compiled is None:
        print(f"  core Plant.step, compiled     not available: {message}")
    else:
        print(
            f"  core Plant.step, compiled     {compiled * 1e3:8.3f} ms   {core / compiled:.1f} x faster than "
            f"uncompiled; {compiled / 0.01:.3f} of real time"
        )
    print(
        f"  FMU through fmpy              {fmu * 1e3:8.3f} ms   {fmu / core:.2f} x core; {fmu / 0.01:.2f} of real time"
    )
    if native is None:
        print("  native FMU through fmpy       not built (make fmus builds it where gcc is found)")
    else:
        print(
            f"  native FMU through fmpy       {native * 1e6:8.1f} us   {fmu / native:.1f} x faster than the PythonFMU "
            f"plant; {native / 0.01:.4f} of real time (set, step and get, fmpy's ctypes calls included)"
        )
    if native_c is not None:
        print(
            f"  native fmi2DoStep from C      {native_c * 1e6:8.1f} us   {fmu / native_c:.1f} x faster than the "
            f"PythonFMU plant through fmpy; {native / native_c:.1f} x less than through fmpy (aim: under 30 us)"
        )


def native_step_in_c(fmu: Path, hold: np.ndarray, steps: int = 1000) -> float | None:
    """The native FMU's fmi2DoStep timed from C (benchmarks/native_step.c), s per step; None without gcc."""
    compiler = c_compiler()
    if compiler is None:
        return None
    with tempfile.TemporaryDirectory() as work:
        folder = Path(work)
        with zipfile.ZipFile(fmu) as archive:
            archive.extractall(folder)
        program = folder / "native_step"
        headers = Path(fmpy.__file__).parent / "c-code"
        source = Path(__file__).with_name("native_step.c")
        subprocess.run([compiler, "-O2", f"-I{headers}", str(source), "-o", str(program), "-ldl"], check=True)
        binary = folder / "binaries" / "linux64" / f"{fmu.stem}.so"
        guid = read_model_description(str(fmu)).guid
        forces = [repr(float(f)) for f in hold]
        result = subprocess.run([str(program), str(binary), guid, *forces, str(steps)], capture_output=True, text=True)
        if result.returncode != 0:
            raise RuntimeError(f"native_step failed: {result.stderr.strip()}")
        return float(result.stdout) * 1e-6


if __name__ == "__main__":
    main()
