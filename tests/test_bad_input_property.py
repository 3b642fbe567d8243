"""Property test: random parameters, inputs and step sizes thrown at every FMU through fmpy.

Whatever comes in, each FMU either steps and gives finite outputs, or answers fmi2Error with a
logged message; it never crashes its host (that would end this process), never answers
fmi2Fatal, and the next instance still works.
"""

from __future__ import annotations

import math
from pathlib import Path

import pytest
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from stewart_fmu.cosim.host import FmuHost
from stewart_fmu.model.platform import FORCE_NAMES, HOME_POSE, LEG_NAMES, POSE_NAMES
from stewart_fmu.trajectories import REFERENCE_POSE_NAMES

FMI2_ERROR = 3
EXAMPLES = 60
TRIED: dict[str, int] = {}

_REALS = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.floats(-1.0, 1.0),
    st.sampled_from([0.0, -0.0, 1e-300, 1e300, 0.5, 0.56, 20.0, -20.0]),
)
_STEPS = st.sampled_from([0.01, 0.01, 0.005, 0.02, 0.0, -0.01, math.nan, math.inf, 1e-9])
# Inputs of a platform at rest at home, following a reference at home: what a run starts from.
_HOME_INPUTS = {
    **dict(zip(POSE_NAMES, HOME_POSE, strict=True)),
    **dict(zip(REFERENCE_POSE_NAMES, HOME_POSE, strict=True)),
    **dict.fromkeys(LEG_NAMES, 0.5630163),
    **dict.fromkeys(FORCE_NAMES, 3.866),
}


def _sensible_inputs(variables: dict) -> dict:
    return {n: _HOME_INPUTS.get(n, 0.0) for n, v in variables.items() if v.causality == "input"}


@pytest.fixture(scope="module")
def unzipped(fmu_dir: Path) -> dict[str, tuple[str, dict]]:
    """Each FMU extracted once, and its variables by name."""
    out = {}
    for name in ("StewartPlatform", "Trajectory", "PID", "NMPC"):
        path = str(fmu_dir / f"{name}.fmu")
        out[name] = (path, extract(path), {v.name: v for v in read_model_description(path).modelVariables})
    return out


def _value(variable: object, draw: st.DrawFn) -> object:
    if variable.type == "Boolean":
        return draw(st.booleans())
    if variable.type == "Integer":
        return draw(st.integers(-5, 80))
    if variable.type == "String":
        return draw(st.one_of(st.sampled_from(["circle", "eight_osc", "", "CIRCLE"]), st.text(max_size=8)))
    return draw(_REALS)


@st.composite
def _case(draw: st.DrawFn, variables: dict) -> tuple[dict, dict, float, bool]:
    parameters = sorted(n for n, v in variables.items() if v.causality == "parameter")
    inputs = sorted(n for n, v in variables.items() if v.causality == "input")
    chosen = draw(st.lists(st.sampled_from(parameters), max_size=3, unique=True))
    parameter_values = {name: _value(variables[name], draw) for name in chosen}
    input_values = {}
    if inputs:
        for name in draw(st.lists(st.sampled_from(inputs), max_size=4, unique=True)):
            input_values[name] = draw(_REALS)
    # Inputs set in initialization mode reach the NMPC's preparation of its first step.
    return parameter_values, input_values, draw(_STEPS), draw(st.booleans())


def _check(fmu: str, unzipped: dict, case: tuple[dict, dict, float, bool]) -> None:
    path, folder, variables = unzipped[fmu]
    parameters, inputs, step, inputs_first = case
    TRIED[fmu] = TRIED.get(fmu, 0) + 1
    host = FmuHost(Path(path), f"fuzz_{fmu}", unzip_dir=folder)
    values = {**_sensible_inputs(variables), **inputs}
    try:
        try:
            host.enter_initialization(**parameters)
            if inputs_first:
                host.set(**values)
            host.slave.exitInitializationMode()
            if not inputs_first:
                host.set(**values)
            host.slave.doStep(0.0, step)
        except FMICallException as error:
            assert error.status == FMI2_ERROR, (error.status, host.messages)
            assert host.errors(), "an fmi2Error must come with a logged message"
            return
        outputs = [n for n, v in variables.items() if v.causality == "output" and v.type == "Real"]
        assert all(math.isfinite(value) for value in host.get(*outputs)), host.get(*outputs)
    finally:
        host.close()


@pytest.mark.parametrize("fmu", ["StewartPlatform", "Trajectory", "PID", "NMPC"])
def test_random_bad_input_gives_finite_outputs_or_a_clean_fmi2_error(fmu: str, unzipped: dict) -> None:
    @settings(max_examples=EXAMPLES, deadline=None, suppress_health_check=[HealthCheck.too_slow], database=None)
    @given(case=_case(unzipped[fmu][2]))
    def run(case: tuple[dict, dict, float, bool]) -> None:
        _check(fmu, unzipped, case)

    run()
    # The next instance, with nothing wrong, still works.
    host = FmuHost(Path(unzipped[fmu][0]), f"after_fuzz_{fmu}", unzip_dir=unzipped[fmu][1])
    try:
        host.initialize()
        host.set(**_sensible_inputs(unzipped[fmu][2]))
        host.slave.doStep(0.0, 0.01)
    finally:
        host.close()
    assert TRIED[fmu] >= EXAMPLES
