"""Shared fixtures: one model per session, and the FMUs built once into a temporary folder."""

from __future__ import annotations

import zipfile
from pathlib import Path

import pytest

from stewart_fmu.fmu.build import RECIPES, build_fmu
from stewart_fmu.model.model import StewartModel
from stewart_fmu.model.platform import StewartPlatformModel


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
    return folder


@pytest.fixture(scope="session")
def nmpc_functions():
    """The NMPC's prediction functions, compiled (cached like `make fmus` caches them)."""
    from stewart_fmu.control.nmpc_functions import LIBRARY_NAME, NmpcFunctions
    from stewart_fmu.fmu.build import COMPILE_CACHE
    from stewart_fmu.model.compiled import compile_function

    functions = NmpcFunctions.build()
    library, message = compile_function(functions.all(), COMPILE_CACHE, LIBRARY_NAME)
    return NmpcFunctions.load(str(library)) if library is not None else functions


def without_member(fmu: Path, member: str, folder: Path) -> Path:
    """A copy of ``fmu`` in ``folder`` without the archive member ``member`` (a compiled library)."""
    stripped = folder / fmu.name
    with zipfile.ZipFile(fmu) as source, zipfile.ZipFile(stripped, "w") as target:
        for item in source.infolist():
            if item.filename != member:
                target.writestr(item, source.read(item))
    return stripped
