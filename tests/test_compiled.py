"""The compiled plant step (generated C, as shipped in the FMU) equals the uncompiled one."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from stewart_fmu.fmu.build import COMPILE_CACHE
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
