"""Shared fixtures (one model per session, the FMUs built once into a temporary folder) and helpers."""

from __future__ import annotations

import shutil
import subprocess
import zipfile
from collections.abc import Callable
from pathlib import Path

import fmpy
import numpy as np
import pandas as pd
import pytest
from fmpy import read_model_description
from fmpy.fmi2 import fmi2Error
from fmpy.fmi3 import FMU3Slave

from stewart_fmu.control.nmpc import Nmpc
from stewart_fmu.cosim.host import FMICallException, FmuHost
from stewart_fmu.cosim.ssp import Scenario
from stewart_fmu.fmu.build import build_fmu
from stewart_fmu.fmu.recipes import RECIPES
from stewart_fmu.model.compiled import c_compiler
from stewart_fmu.model.model import StewartModel
from stewart_fmu.model.plant import Plant
from stewart_fmu.model.platform import StewartPlatformModel
from stewart_fmu.native.build import VARIANTS, build_native
from stewart_fmu.trajectories import get_trajectory

STEP = 0.01
"""The control step of the closed loops (s), the scenarios' step."""


@pytest.fixture(scope="session")
def functions() -> StewartModel:
    return StewartModel()


@pytest.fixture(scope="session")
def model(functions: StewartModel) -> StewartPlatformModel:
    return StewartPlatformModel(functions=functions)


@pytest.fixture(scope="session")
def fmu_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The project's FMUs, built as `make fmus` builds them."""
    folder = tmp_path_factory.mktemp("fmus")
    for recipe in RECIPES.values():
        build_fmu(recipe, folder)
    if c_compiler() is not None:  # the native twins (C, FMI 2.0 and 3.0), from the PythonFMU FMUs' variables
        for name, variant in VARIANTS.items():
            build_native(folder / f"{variant.twin.twin}.fmu", folder, name)
    return folder


@pytest.fixture(scope="session")
def native_nmpc_library() -> Path:
    """The NMPC's C (real-time iteration, estimator, search, controller), compiled into the build's cache."""
    from stewart_fmu.fmu.build import COMPILE_CACHE
    from stewart_fmu.native.daqp import DaqpUnavailableError
    from stewart_fmu.native.nmpc_rti import compile_rti

    if c_compiler() is None:
        pytest.skip("no C compiler here")
    try:
        return compile_rti(COMPILE_CACHE)
    except DaqpUnavailableError as error:
        pytest.skip(str(error))


@pytest.fixture(scope="session")
def nmpc_functions():
    """The NMPC's prediction functions, compiled (cached like `make fmus` caches them)."""
    from stewart_fmu.control.nmpc_functions import LIBRARY_NAME, NmpcFunctions
    from stewart_fmu.fmu.build import COMPILE_CACHE
    from stewart_fmu.model.compiled import compile_function

    functions = NmpcFunctions.build()
    library, message = compile_function(functions.all(), COMPILE_CACHE, LIBRARY_NAME)
    return NmpcFunctions.load(str(library)) if library is not None else functions


FMI2_ERROR = fmi2Error
"""The status of a refused call (fmi3Error has the same number)."""


def expect_fmi2_error(host: FmuHost, call: Callable[[], object], *words: str) -> str:
    """Run ``call``, which must fail with fmi2Error and log an error holding every one of ``words``.

    Only the messages the call itself logged count; they are returned, joined by `` | ``.
    """
    seen = len(host.messages)
    with pytest.raises(FMICallException) as raised:
        call()
    assert raised.value.status == FMI2_ERROR, host.messages[seen:]
    logged = " | ".join(text for status, text in host.messages[seen:] if status >= FMI2_ERROR)
    for word in words:
        assert word in logged, (word, logged)
    return logged


class Fmi3Host:
    """The FMI 3.0 native plant through fmpy's FMU3Slave, by variable name, its messages kept."""

    def __init__(self, path: Path, name: str) -> None:
        description = read_model_description(str(path))
        self.references = {v.name: v.valueReference for v in description.modelVariables}
        self.types = {v.name: v.type for v in description.modelVariables}
        self.messages: list[tuple[int, str]] = []
        self.slave = FMU3Slave(
            guid=description.guid,
            unzipDirectory=fmpy.extract(str(path)),
            modelIdentifier=description.coSimulation.modelIdentifier,
            instanceName=name,
        )
        self.slave.instantiate(
            logMessage=lambda env, status, category, text: self.messages.append((status, text.decode()))
        )

    def enter_initialization(self, **parameters: float) -> None:
        """Enter initialization mode and set ``parameters`` there (as :meth:`FmuHost.enter_initialization`)."""
        self.slave.enterInitializationMode()
        self.set(**parameters)

    def errors(self) -> list[str]:
        """Messages logged with status fmi3Error or worse."""
        return [text for status, text in self.messages if status >= FMI2_ERROR]

    def set(self, **values: float) -> None:
        """Set variables by name, as their FMI 3.0 types say (Float64, Int32, Boolean)."""
        for name, value in values.items():
            setter = {"Int32": self.slave.setInt32, "Boolean": self.slave.setBoolean}.get(
                self.types[name], self.slave.setFloat64
            )
            setter([self.references[name]], [value])

    def get(self, *names: str) -> list[float]:
        return self.slave.getFloat64([self.references[n] for n in names])

    def close(self) -> None:
        """Terminate (refused, and ignored, where it is not allowed: before initialization is over) and free."""
        try:
            self.slave.terminate()
        except FMICallException:
            pass
        self.slave.freeInstance()


def reference_scenario(parent: Path, trajectory: str, controller: str, fmu_dir: Path) -> Path:
    """The folder ``parent/<trajectory>_<controller>`` holding that reference scenario, on the FMUs in ``fmu_dir``."""
    from stewart_fmu.cosim.ssp import SSD_FILE
    from stewart_fmu.studies.catalogue import scenario_xml

    folder = parent / f"{trajectory}_{controller}"
    folder.mkdir(parents=True, exist_ok=True)
    (folder / SSD_FILE).write_text(scenario_xml(trajectory, controller, fmu_folder=str(fmu_dir)))
    return folder


def robustness_scenario(parent: Path, name: str, fmu_dir: Path) -> Path:
    """The folder ``parent/<name>`` holding robustness scenario ``name`` (20 s), on the FMUs in ``fmu_dir``."""
    from stewart_fmu.cosim.ssp import SSD_FILE
    from stewart_fmu.studies.robustness import robustness_xml

    folder = parent / name
    folder.mkdir(parents=True, exist_ok=True)
    (folder / SSD_FILE).write_text(robustness_xml(name, str(fmu_dir)))
    return folder


def run_loop(folder: Path, native: bool, seconds: float, algorithm: str | None = None) -> pd.DataFrame:
    """A scenario run by our master, every component on its PythonFMU FMU or (``native``) on its native twin.

    A run the controller cannot hold (a leg out of its stroke) gives what it recorded until then.
    """
    from stewart_fmu.cosim.master import Master, StoppedRunError
    from stewart_fmu.cosim.native_twins import use_native_twins
    from stewart_fmu.cosim.ssp import load_scenario

    scenario = load_scenario(folder)
    if native:
        assert use_native_twins(scenario) == []  # every component has a twin
    try:
        return Master(scenario, algorithm, progress=False).run(seconds)
    except StoppedRunError as stopped:
        return stopped.frame


def run_omsimulator_or_skip(scenario: Scenario, seconds: float) -> pd.DataFrame:
    """``run_omsimulator``, skipping where the installed OMSimulator cannot load an FMI 3.0 FMU (2.x: FMI 2.0 alone)."""
    from stewart_fmu.cosim.master import FailedRunError
    from stewart_fmu.cosim.omsimulator_engine import omsimulator_executable, run_omsimulator

    if omsimulator_executable() is None:
        pytest.skip("OMSimulator is not installed here")
    try:
        return run_omsimulator(scenario, seconds)
    except FailedRunError as error:
        if "upported FMI version" in str(error):  # (2.1 prints "Unsupported" as "upported")
            pytest.skip(f"this OMSimulator runs FMI 2.0 FMUs alone (scenario {scenario.name})")
        raise


def without_member(fmu: Path, member: str, folder: Path) -> Path:
    """A copy of ``fmu`` in ``folder`` without the archive member ``member`` (a compiled library)."""
    stripped = folder / fmu.name
    with zipfile.ZipFile(fmu) as source, zipfile.ZipFile(stripped, "w") as target:
        for item in source.infolist():
            if item.filename != member:
                target.writestr(item, source.read(item))
    return stripped


def nmpc_closed_loop(
    controller: Nmpc,
    trajectory: str,
    steps: int,
    prepare: bool = False,
    prepare_next: bool = False,
    plant: Plant | None = None,
    wrench: Callable[[float], np.ndarray] | None = None,
    jacobi: bool = False,
    sense: Callable[[Nmpc, Plant], np.ndarray] | None = None,
    sensor_delay: int = 0,
) -> dict:
    """Run ``controller`` on a plant (the core one from rest at home by default) for ``steps`` steps of ``trajectory``.

    ``prepare``: its first step prepared from the initial values, as the NMPC FMU does when it
    leaves initialization; ``prepare_next``: the next step prepared after each step, as the FMU
    does after setting its forces. ``wrench(t)``: an external wrench on the platform over the
    step from ``t``; ``jacobi``: the loop in Jacobi order (the controller reads the reference
    of now, its force acts one step later); ``sense(controller, plant)``: the state the
    controller is given (the plant's own by default), ``sensor_delay`` samples late. Returns
    ``forces``, ``errors`` (position error, m), ``status``, ``poses`` and ``delays`` (the loop
    delay the controller predicted with), one row per step.
    """
    plant = plant or Plant()
    reference = get_trajectory(trajectory)
    lead = 0 if jacobi else 1  # Gauss-Seidel: the trajectory has stepped before the controller
    if prepare:  # as the NMPC FMU does when it leaves initialization
        pose, rate, _ = reference.evaluate(0.0)
        controller.prepare(np.concatenate([plant.pose, plant.rates]), pose[0], rate[0])
    forces, errors, statuses, poses, delays = [], [], [], [], []
    acting = np.zeros(6)
    measurements: list[np.ndarray] = []
    for k in range(steps):
        pose, rate, _ = reference.evaluate((k + lead) * STEP)
        state = np.concatenate([plant.pose, plant.rates]) if sense is None else sense(controller, plant)
        measurements.append(state)
        state = measurements[max(0, len(measurements) - 1 - sensor_delay)]
        result = controller.step(state, pose[0], rate[0])
        delays.append(int(controller.memory.loop_delay) if hasattr(controller, "memory") else -1)  # (C: none)
        if not jacobi:
            acting = result.force
        plant.step(acting, STEP, np.zeros(6) if wrench is None else wrench(k * STEP))
        acting = result.force
        if prepare_next:
            controller.prepare_next()
        forces.append(result.force)
        statuses.append(result.status)
        poses.append(plant.pose)
        target, _, _ = reference.evaluate((k + 1) * STEP)
        errors.append(np.linalg.norm(plant.pose[:3] - target[0][:3]))
    return {
        "forces": np.array(forces),
        "errors": np.array(errors),
        "status": np.array(statuses),
        "poses": np.array(poses),
        "delays": np.array(delays),
    }


def built_from_sources(fmu: Path, tmp_path: Path) -> Path:
    """The FMU unpacked without its binaries and built again by fmpy from its sources alone (its folder)."""
    if shutil.which("cmake") is None:
        pytest.skip("fmpy builds source FMUs with cmake")
    from fmpy.build import build_platform_binary

    folder = tmp_path / "from_sources"
    with zipfile.ZipFile(fmu) as archive:
        archive.extractall(folder)
    shutil.rmtree(folder / "binaries")
    (tmp_path / "build").mkdir()
    # Debug: gcc -O0 compiles the generated model in seconds (-O2 takes about a minute), the same arithmetic.
    # libm as the README tells a user: fmpy's CMake project links no library of its own.
    options = {"CMAKE_C_STANDARD_LIBRARIES:STRING": "-lm"}
    build_platform_binary(folder.resolve(), tmp_path / "build", configuration="Debug", cmake_options=options)
    return folder


def needed_libraries(binary: Path) -> set[str]:
    """The shared libraries a binary loads (``ldd``), less the kernel's and the loader's."""
    output = subprocess.run(["ldd", str(binary)], text=True, capture_output=True, check=True).stdout
    libraries = {line.split()[0] for line in output.splitlines() if line.strip()}
    return libraries - {"linux-vdso.so.1", "/lib64/ld-linux-x86-64.so.2"}


def wine_program() -> str | None:
    """wine's 64-bit loader, where wine is installed."""
    return shutil.which("wine64") or next((p for p in ("/usr/lib/wine/wine64",) if Path(p).is_file()), None)


def wine_environment(folder: Path) -> dict[str, str]:
    """The environment of a wine prefix made in ``folder`` and booted, for a win64 program to run in.

    Booting a new prefix is wine's own start-up, before any program of ours runs; under a full
    test run's load it once failed to load wine's own kernel32.dll. It is tried once more, in a
    fresh prefix, so that what a test judges is its one run of our program.
    """
    wine = wine_program()
    for prefix in ("wine", "wine_again"):
        environment = {"WINEDEBUG": "-all", "HOME": str(folder), "WINEPREFIX": str(folder / prefix)}
        boot = subprocess.run(
            [wine, "wineboot", "--init"], env=environment, capture_output=True, text=True, timeout=300
        )
        if boot.returncode == 0:
            return environment
    raise AssertionError(f"wine could not make a prefix: {boot.stderr[-1000:]}")
