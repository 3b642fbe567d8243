"""The project code the FMUs carry: their adapters' imports within :mod:`stewart_fmu`, followed through.

The FMUs ship the modules their adapters import (directly or through other project modules,
with their packages' ``__init__``), not the whole package: the command line, the master, the
plots and the build stay out. Imports are read from the source (``ast``), including those
inside functions, so nothing an FMU may run is left out.

Every FMU carries the modules of all the adapters, not only its own: one Python interpreter
serves every FMU in a process, so the first FMU loaded provides the ``stewart_fmu`` package
for all of them, and a PID loaded after the plant must find the controllers there.
"""

from __future__ import annotations

import ast
import shutil
from collections.abc import Iterable
from pathlib import Path

PACKAGE = "stewart_fmu"
SOURCE_ROOT = Path(__file__).resolve().parents[2]
"""The folder that holds the ``stewart_fmu`` package."""


def _module_file(module: str) -> Path | None:
    """The source file of a project module or package, or None when ``module`` names none."""
    base = SOURCE_ROOT.joinpath(*module.split("."))
    for candidate in (base.with_suffix(".py"), base / "__init__.py"):
        if candidate.is_file():
            return candidate
    return None


def _imported_names(path: Path) -> set[str]:
    """Project module names that ``path`` imports (for ``from a import b``: ``a`` and ``a.b``)."""
    names: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names if alias.name.split(".")[0] == PACKAGE)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            if node.module.split(".")[0] == PACKAGE:
                names.add(node.module)
                names.update(f"{node.module}.{alias.name}" for alias in node.names)
    return names


def carried_modules(modules: Iterable[str]) -> dict[str, Path]:
    """Every project module that ``modules`` need, by name, with its source file."""
    found: dict[str, Path] = {}
    pending = list(modules)
    while pending:
        name = pending.pop()
        if name in found:
            continue
        path = _module_file(name)
        if path is None:  # an imported name that is not a module (a class, a constant)
            continue
        found[name] = path
        parts = name.split(".")
        pending.extend(".".join(parts[:i]) for i in range(1, len(parts)))  # the packages, run on import
        pending.extend(_imported_names(path))
    return found


def copy_carried_code(modules: Iterable[str], destination: Path) -> Path:
    """Copy the modules that ``modules`` need into ``destination/stewart_fmu``; return that folder."""
    for path in carried_modules(modules).values():
        target = destination / path.relative_to(SOURCE_ROOT)
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(path, target)
    return destination / PACKAGE
