"""The compiled plant step and model functions (generated C, as shipped in the FMUs) equal the uncompiled ones."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from stewart_fmu.fmu.build import COMPILE_CACHE
from stewart_fmu.fmu.resources import compile_model
from stewart_fmu.model.model import StewartModel
from stewart_fmu.model.plant import Plant, compile_step, load_step
from stewart_fmu.model.platform import HOME_POSE, StewartPlatformModel


def test_compiled_and_uncompiled_steps_agree(model: StewartPlatformModel, fmu_dir: Path) -> None:
    # fmu_dir first: the FMU build has compiled (and cached) the same library already.
    library, message = compile_step(model.functions, COMPILE_CACHE)
    if library is None:
        pytest.skip(f"no compiled step on this machine: {message}")
    compiled = Plant(model, step_function=load_step(library))
    uncompiled = Plant(model)
    rng = np.random.default_rng(12)
    hold = model.static_forces(HOME_POSE)
    for _ in range(50):
        forces = hold + rng.normal(size=6) * 0.3
        assert np.allclose(compiled.step(forces, 0.01), uncompiled.step(forces, 0.01), rtol=0, atol=1e-13)


def test_the_loaded_model_computes_what_the_symbolic_one_does(model: StewartPlatformModel, fmu_dir: Path) -> None:
    # What the plant and PID FMUs run: every function of the model read from the library they ship.
    library, message = compile_model(COMPILE_CACHE, model.functions)
    if library is None:
        pytest.skip(f"no compiled step on this machine: {message}")
    loaded = StewartModel.load(str(library))
    rng = np.random.default_rng(3)
    checked = 0
    for name in StewartModel.FUNCTION_NAMES:
        symbolic, compiled = getattr(model.functions, name), getattr(loaded, name)
        assert compiled.name_in() == symbolic.name_in() and compiled.name_out() == symbolic.name_out(), name
        for _ in range(5):
            arguments = {"p": model.p, "q": np.asarray(HOME_POSE) + rng.normal(size=6) * 0.02}
            arguments["x"] = np.r_[arguments["q"], rng.normal(size=6) * 0.1]
            arguments["g"] = np.asarray(model.functions.geometry(model.p))
            for other in ("qd", "qdd", "w"):
                arguments[other] = rng.normal(size=6) * 0.1
            arguments["F"] = model.static_forces(HOME_POSE) + rng.normal(size=6)
            given = {key: arguments[key] for key in symbolic.name_in()}
            expected, got = symbolic.call(given), compiled.call(given)
            for output in symbolic.name_out():
                want, have = expected[output].full(), got[output].full()  # (numpy on casadi values is deprecated)
                scale = max(1.0, float(np.abs(want).max()))
                assert np.allclose(have, want, rtol=0, atol=1e-12 * scale), (name, output)
                checked += 1
    assert checked >= 5 * len(StewartModel.FUNCTION_NAMES)
