"""Build the project's FMUs (``make fmus``): PythonFMU, then three fixes to the archive.

1. ``modelDescription.xml``: units and allowed ranges (``min``, ``max``) from each adapter's
   variable table (PythonFMU writes neither) and ``ModelStructure/InitialUnknowns`` for the
   outputs (PythonFMU 0.7.0 leaves it out, which ``fmpy validate`` reports). Outputs only
   change in ``doStep``, so they depend on no input: ``dependencies=""``.
2. ``binaries/linux64``: the status shim (``status_shim.c``, compiled with gcc) becomes
   ``<model>.so`` and loads PythonFMU's library beside it, so that errors reach the host as
   fmi2Error. Without gcc the FMU keeps PythonFMU's binary and a warning says so.
3. ``resources/``: only the project modules the adapter imports (:mod:`carried_code`),
   ``requirements.txt`` (their runtime dependencies), and the libraries the adapter compiles
   (``compiled_libraries``: the plant's RK4 step, the NMPC's functions), cached by content in
   ``~/.cache/stewart-fmu``; the FMU falls back to CasADi's virtual machine, with a warning,
   where one is missing or cannot be loaded.
"""

from __future__ import annotations

import subprocess
import sys
import tempfile
import zipfile
from collections.abc import Iterable
from pathlib import Path
from xml.dom import minidom
from xml.etree import ElementTree

import fmpy
from fmpy import read_model_description
from pythonfmu.builder import FmuBuilder

from stewart_fmu.files import atomic_path
from stewart_fmu.fmu.carried_code import copy_carried_code
from stewart_fmu.fmu.python_env import embedding_environment
from stewart_fmu.fmu.recipes import RECIPES, FmuRecipe
from stewart_fmu.fmu.variables import Variable
from stewart_fmu.model.compiled import CACHE_DIR, c_compiler

FMU_DIR = Path(__file__).resolve().parent
SHIM_SOURCE = FMU_DIR / "status_shim.c"
RUNTIME_REQUIREMENTS = FMU_DIR / "requirements.txt"


COMPILE_CACHE = CACHE_DIR
"""Where compiled libraries are kept between builds (set STEWART_FMU_CACHE to move it)."""


ADAPTER_MODULES = tuple(recipe.module for recipe in RECIPES.values())
"""What every FMU's code is made of (see :mod:`stewart_fmu.fmu.carried_code` for why all of them)."""


def patch_model_description(xml: bytes, variables: Iterable[Variable]) -> bytes:
    """Add units, ranges (``min``, ``max``) and ``InitialUnknowns`` to a PythonFMU ``modelDescription.xml``."""
    root = ElementTree.fromstring(xml)
    variables = list(variables)
    used = sorted({v.unit for v in variables if v.unit})
    if used:
        definitions = ElementTree.Element("UnitDefinitions")
        for unit in used:
            ElementTree.SubElement(definitions, "Unit", name=unit)
        position = list(root).index(root.find("CoSimulation")) + 1
        root.insert(position, definitions)
    declared = {v.name: v for v in variables}
    for scalar in root.find("ModelVariables"):
        variable = declared.get(scalar.get("name"))
        real = scalar.find("Real")
        if real is not None and variable is not None and variable.unit:
            real.set("unit", variable.unit)
        number = real if real is not None else scalar.find("Integer")
        if number is not None and variable is not None:
            for attribute, bound in (("min", variable.low), ("max", variable.high)):
                if bound is not None:
                    number.set(attribute, repr(float(bound)) if real is not None else str(int(bound)))
    structure = root.find("ModelStructure")
    outputs = structure.find("Outputs")
    if outputs is not None:
        initial = ElementTree.SubElement(structure, "InitialUnknowns")
        for unknown in outputs:
            unknown.set("dependencies", "")
            ElementTree.SubElement(initial, "Unknown", index=unknown.get("index"), dependencies="")
    text = ElementTree.tostring(root, encoding="unicode")
    return minidom.parseString(text).toprettyxml(indent="  ", encoding="UTF-8")


def compile_shim(inner_library: str, model_identifier: str, guid: str, output: Path) -> str | None:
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
        f'-DMODEL_IDENTIFIER="{model_identifier}"',
        f'-DMODEL_GUID="{guid}"',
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


ENTRY_SCRIPT = '''"""PythonFMU's entry to the {identifier} FMU (written by stewart_fmu.fmu.build)."""

import ctypes
import sys

# PythonFMU 0.7.0's library runs this script again at each instantiation, with a dictionary of
# its own for what the script defines, and looks for the slave class there. What it finds costs
# memory it never gives back (the repr of every class in the class's MRO), so the script binds
# no class there: it puts the adapter class in the module's own dictionary, under its name (for
# PythonFMU's builder) and under "", which is where the library, having found none, looks.
globals()[""] = globals()["{identifier}"] = __import__("{module}", fromlist=["{identifier}"]).{identifier}

# The library also drops one reference to this module's dictionary after running the script (a
# borrowed one it never took): take it here, or the dictionary is freed under the module.
ctypes.pythonapi.Py_IncRef(ctypes.py_object(globals()))


def _drop_repeated_resources_entry() -> None:
    """Drop the resources folder's entry that the library just put first on sys.path, if it is there already.

    The library makes a new string for it at each instantiation and never releases its reference;
    it is released here when that reference is the only one left besides this function's.
    """
    entry = sys.path.pop(0)
    if entry in sys.path and sys.getrefcount(entry) == 3:  # this name, getrefcount's argument, the library's
        ctypes.pythonapi.Py_DecRef(ctypes.py_object(entry))
    else:
        sys.path.insert(0, entry)


_drop_repeated_resources_entry()
'''


def entry_script(recipe: FmuRecipe, folder: Path) -> Path:
    """The script PythonFMU runs: it names the adapter class in its module, and defines none.

    PythonFMU 0.7.0's library executes the script again at every instantiation and keeps what
    it finds there: a class defined in the script would be a new class and variable table each
    time (24 to 42 kB per instantiate and free), an imported one the reprs of its MRO (1 to 3 kB).
    The script also makes up for two reference counts the library gets wrong (see its comments).
    """
    folder.mkdir(parents=True, exist_ok=True)
    script = folder / f"{recipe.model_identifier}_entry.py"
    script.write_text(ENTRY_SCRIPT.format(identifier=recipe.model_identifier, module=recipe.module), encoding="utf-8")
    return script


def build_fmu(recipe: FmuRecipe, destination: Path) -> Path:
    """Build one FMU into ``destination`` and return its path."""
    destination.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="stewart_fmu_build_") as temp:
        temp_dir = Path(temp)
        raw = FmuBuilder.build_FMU(
            entry_script(recipe, temp_dir / "entry"),
            dest=temp_dir / f"{recipe.model_identifier}.fmu",
            project_files=[copy_carried_code(ADAPTER_MODULES, temp_dir / "code"), RUNTIME_REQUIREMENTS],
            needsExecutionTool="true",
            canGetAndSetFMUstate="true",
            canSerializeFMUstate="true",
        )
        target = destination / f"{recipe.model_identifier}.fmu"
        library = f"binaries/linux64/{recipe.model_identifier}.so"
        inner_name = f"{recipe.model_identifier}_pythonfmu.so"
        shim = temp_dir / "shim.so"
        guid = read_model_description(str(raw)).guid
        problem = compile_shim(inner_name, recipe.model_identifier, guid, shim)
        if problem:
            print(
                f"warning: {recipe.model_identifier}: status shim not built ({problem}); "
                "errors will reach the host as fmi2Discard/fmi2Fatal",
                file=sys.stderr,
            )
        with (
            atomic_path(target) as written,
            zipfile.ZipFile(raw) as source,
            zipfile.ZipFile(written, "w", zipfile.ZIP_DEFLATED) as out,
        ):
            for item in source.infolist():
                data = source.read(item)
                name = item.filename
                if name == "modelDescription.xml":
                    data = patch_model_description(data, recipe.adapter().VARIABLES)
                elif name == library and not problem:
                    out.writestr(f"binaries/linux64/{inner_name}", data)
                    data = shim.read_bytes()
                elif "__pycache__" in name or name.endswith((".pyc", ".c", ".h")):
                    continue
                out.writestr(name, data)
            for resource, path in recipe.adapter().compiled_libraries(COMPILE_CACHE).items():
                out.write(path, f"resources/{resource}")
    return target
