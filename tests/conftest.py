"""Shared fixtures: one model per session, and the FMUs built once into a temporary folder."""

from __future__ import annotations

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
