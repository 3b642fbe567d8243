"""Build the project's FMUs (``make fmus``): PythonFMU, then three fixes to the archive.

1. ``modelDescription.xml``: units from each adapter's variable table (PythonFMU writes
   none) and ``ModelStructure/InitialUnknowns`` for the outputs (PythonFMU 0.7.0 leaves it
   out, which ``fmpy validate`` reports). Outputs only change in ``doStep``, so they depend on
   no input: ``dependencies=""``.
2. ``binaries/linux64``: the status shim (``status_shim.c``, compiled with gcc) becomes
   ``<model>.so`` and loads PythonFMU's library beside it, so that errors reach the host as
   fmi2Error. Without gcc the FMU keeps PythonFMU's binary and a warning says so.
3. ``resources/requirements.txt``: the runtime dependencies of the project code it carries.
4. For the plant, ``resources/plant_step.so``: the RK4 step generated as C and compiled
   (cached by content in ``~/.cache/stewart-fmu``); the FMU falls back to CasADi's virtual
   machine, with a warning, where it is missing or cannot be loaded.
"""

from __future__ import annotations

import importlib
import os
import subprocess
import sys
import tempfile
import zipfile
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from xml.dom import minidom
from xml.etree import ElementTree

import fmpy
from pythonfmu.builder import FmuBuilder

from stewart_fmu.fmu.python_env import embedding_environment
from stewart_fmu.fmu.variables import Variable
from stewart_fmu.model.compiled import c_compiler

PACKAGE_DIR = Path(__file__).resolve().parents[1]
FMU_DIR = Path(__file__).resolve().parent
SHIM_SOURCE = FMU_DIR / "status_shim.c"
RUNTIME_REQUIREMENTS = FMU_DIR / "requirements.txt"


COMPILE_CACHE = Path(os.environ.get("STEWART_FMU_CACHE", Path.home() / ".cache" / "stewart-fmu"))
"""Where compiled libraries are kept between builds (set STEWART_FMU_CACHE to move it)."""


@dataclass(frozen=True)
class FmuRecipe:
    """What goes into one FMU: the adapter script and its class, and compiled resources."""

    model_identifier: str
    script: Path
    module: str
    compiled: Callable[[], dict[str, Path]] = dict


def _compiled_plant_step() -> dict[str, Path]:
    from stewart_fmu.fmu.stewart_platform_fmu import COMPILED_STEP_LIBRARY
    from stewart_fmu.model.model import StewartModel
    from stewart_fmu.model.plant import compile_step

    library, message = compile_step(StewartModel(), COMPILE_CACHE)
    if library is None:
        print(f"warning: StewartPlatform: plant step not compiled ({message}); it will run uncompiled", file=sys.stderr)
        return {}
    return {COMPILED_STEP_LIBRARY: library}


def _compiled_nmpc_functions() -> dict[str, Path]:
    from stewart_fmu.control.nmpc_functions import LIBRARY_FILE, LIBRARY_NAME, NmpcFunctions
    from stewart_fmu.model.compiled import compile_function

    library, message = compile_function(NmpcFunctions.build().all(), COMPILE_CACHE, LIBRARY_NAME)
    if library is None:
        print(f"warning: NMPC: prediction model not compiled ({message}); it will run uncompiled", file=sys.stderr)
        return {}
    return {LIBRARY_FILE: library}


def _recipe(model_identifier: str, module: str, compiled: Callable[[], dict[str, Path]] = dict) -> FmuRecipe:
    return FmuRecipe(model_identifier, FMU_DIR / f"{module}.py", f"stewart_fmu.fmu.{module}", compiled)


RECIPES: dict[str, FmuRecipe] = {
    recipe.model_identifier: recipe
    for recipe in (
        _recipe("StewartPlatform", "stewart_platform_fmu", _compiled_plant_step),
        _recipe("Trajectory", "trajectory_fmu"),
        _recipe("PID", "pid_fmu"),
        _recipe("NMPC", "nmpc_fmu", _compiled_nmpc_functions),
    )
}


def _variables_of(recipe: FmuRecipe) -> tuple[Variable, ...]:
    module = importlib.import_module(recipe.module)
    return getattr(module, recipe.model_identifier).VARIABLES


def patch_model_description(xml: bytes, variables: Iterable[Variable]) -> bytes:
    """Add units and ``InitialUnknowns`` to a PythonFMU ``modelDescription.xml``."""
    root = ElementTree.fromstring(xml)
    units = {v.name: v.unit for v in variables}
    used = sorted({unit for unit in units.values() if unit})
    if used:
        definitions = ElementTree.Element("UnitDefinitions")
        for unit in used:
            ElementTree.SubElement(definitions, "Unit", name=unit)
        position = list(root).index(root.find("CoSimulation")) + 1
        root.insert(position, definitions)
    for scalar in root.find("ModelVariables"):
        real = scalar.find("Real")
        if real is not None and units.get(scalar.get("name")):
            real.set("unit", units[scalar.get("name")])
    structure = root.find("ModelStructure")
    outputs = structure.find("Outputs")
    if outputs is not None:
        initial = ElementTree.SubElement(structure, "InitialUnknowns")
        for unknown in outputs:
            unknown.set("dependencies", "")
            ElementTree.SubElement(initial, "Unknown", index=unknown.get("index"), dependencies="")
    text = ElementTree.tostring(root, encoding="unicode")
    return minidom.parseString(text).toprettyxml(indent="  ", encoding="UTF-8")


def compile_shim(inner_library: str, output: Path) -> str | None:
    """Compile the status shim; return None, or why it could not be built."""
    compiler = c_compiler()
    if compiler is None:
        return "no C compiler (gcc) found"
    headers = Path(fmpy.__file__).parent / "c-code"
    environment = embedding_environment()
    command = [
        compiler,
        "-O2",
        "-shared",
        "-fPIC",
        f'-DINNER_LIBRARY="{inner_library}"',
        f'-DPYTHON_LIBRARY="{environment["STEWART_FMU_LIBPYTHON"]}"',
        f'-DPYTHON_HOME="{environment["PYTHONHOME"]}"',
        f'-DPYTHON_PATH="{environment["PYTHONPATH"]}"',
        f"-I{headers}",
        f"-I{FMU_DIR}",
        str(SHIM_SOURCE),
        "-o",
        str(output),
        "-ldl",
        "-Wl,-z,nodelete",  # the exit handler must stay loaded until exit (see status_shim.c)
    ]
    result = subprocess.run(command, capture_output=True, text=True, check=False)
    return None if result.returncode == 0 else f"gcc failed: {result.stderr.strip()}"


def build_fmu(recipe: FmuRecipe, destination: Path) -> Path:
    """Build one FMU into ``destination`` and return its path."""
    destination.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="stewart_fmu_build_") as temp:
        temp_dir = Path(temp)
        raw = FmuBuilder.build_FMU(
            recipe.script,
            dest=temp_dir / f"{recipe.model_identifier}.fmu",
            project_files=[PACKAGE_DIR, RUNTIME_REQUIREMENTS],
            needsExecutionTool="true",
            canGetAndSetFMUstate="true",
            canSerializeFMUstate="true",
        )
        target = destination / f"{recipe.model_identifier}.fmu"
        library = f"binaries/linux64/{recipe.model_identifier}.so"
        inner_name = f"{recipe.model_identifier}_pythonfmu.so"
        shim = temp_dir / "shim.so"
        problem = compile_shim(inner_name, shim)
        if problem:
            print(
                f"warning: {recipe.model_identifier}: status shim not built ({problem}); "
                "errors will reach the host as fmi2Discard/fmi2Fatal",
                file=sys.stderr,
            )
        with zipfile.ZipFile(raw) as source, zipfile.ZipFile(target, "w", zipfile.ZIP_DEFLATED) as out:
            for item in source.infolist():
                data = source.read(item)
                name = item.filename
                if name == "modelDescription.xml":
                    data = patch_model_description(data, _variables_of(recipe))
                elif name == library and not problem:
                    out.writestr(f"binaries/linux64/{inner_name}", data)
                    data = shim.read_bytes()
                elif "__pycache__" in name or name.endswith((".pyc", ".c", ".h")):
                    continue
                out.writestr(name, data)
            for resource, path in recipe.compiled().items():
                out.write(path, f"resources/{resource}")
    return target


def main(argv: list[str] | None = None) -> int:
    """Build every FMU (or those named) into ``fmus/``; validate each with fmpy."""
    import argparse

    from fmpy.validation import validate_fmu

    parser = argparse.ArgumentParser(description="Build the stewart-fmu FMUs")
    parser.add_argument("names", nargs="*", help=f"FMUs to build: {', '.join(RECIPES)} (default: all)")
    parser.add_argument("--out", type=Path, default=Path("fmus"), help="output folder (default: fmus)")
    args = parser.parse_args(argv)
    unknown = [name for name in args.names if name not in RECIPES]
    if unknown:
        print(f"error: unknown FMU {unknown[0]!r}; allowed: {', '.join(RECIPES)}", file=sys.stderr)
        return 2
    for name in args.names or RECIPES:
        path = build_fmu(RECIPES[name], args.out)
        problems = validate_fmu(str(path))
        if problems:
            print(f"error: {path} fails fmpy validation: {'; '.join(problems)}", file=sys.stderr)
            return 1
        print(f"built {path} (fmpy validate: no problems)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
