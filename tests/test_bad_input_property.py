"""Property test: random parameters, inputs and step sizes thrown at every FMU through fmpy.

Whatever comes in, each FMU either steps and gives finite outputs, or answers fmi2Error with a
logged message; it never crashes its host (that would end this process), never answers
fmi2Fatal, and the next instance still works. The FMI 3.0 native twins get the same cases
through fmpy's FMU3Slave.
"""

from __future__ import annotations

import math
from pathlib import Path

import pytest
from conftest import FMI2_ERROR, Fmi3Host
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from stewart_fmu.cosim.host import FmuHost
from stewart_fmu.model.platform import HOME_POSE
from stewart_fmu.names import FORCE_NAMES, LEG_NAMES, POSE_NAMES, REFERENCE_POSE_NAMES

FMUS = (
    *("StewartPlatform", "Trajectory", "Disturbance", "Sensors", "PID", "NMPC"),
    *("StewartPlatformNative", "TrajectoryNative", "DisturbanceNative", "SensorsNative", "PIDNative", "NMPCNative"),
)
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
    for name in FMUS:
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


def _steps_or_refuses(host: FmuHost | Fmi3Host, case: tuple[dict, dict, float, bool], variables: dict) -> str:
    """Run ``case`` on a fresh instance: "stepped" with finite outputs, or "refused" with an error logged."""
    parameters, inputs, step, inputs_first = case
    values = {**_sensible_inputs(variables), **inputs}
    try:
        host.enter_initialization(**parameters)
        if inputs_first:
            host.set(**values)
        host.slave.exitInitializationMode()
        if not inputs_first:
            host.set(**values)
        host.slave.doStep(0.0, step)
    except FMICallException as error:
        assert error.status == FMI2_ERROR, (error.status, host.messages)  # fmi3Error is 3 as well
        assert any(host.errors()), "an error status must come with a logged message"
        return "refused"
    outputs = [n for n, v in variables.items() if v.causality == "output" and v.type in ("Real", "Float64")]
    assert all(math.isfinite(value) for value in host.get(*outputs)), host.get(*outputs)
    return "stepped"


def _check(fmu: str, unzipped: dict, case: tuple[dict, dict, float, bool]) -> None:
    path, folder, variables = unzipped[fmu]
    TRIED[fmu] = TRIED.get(fmu, 0) + 1
    host = FmuHost(Path(path), f"fuzz_{fmu}", unzip_dir=folder)
    try:
        _steps_or_refuses(host, case, variables)
    finally:
        host.close()


@pytest.mark.parametrize("fmu", FMUS)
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


@pytest.mark.parametrize("fmu", [f"{name}3" for name in FMUS if name.endswith("Native")])
def test_fmi3_native_fmu_gives_finite_outputs_or_a_clean_fmi3_error(fmu: str, fmu_dir: Path) -> None:
    # The same cases through fmpy's FMU3Slave (its Float64 parameters: the host sets Float64s).
    path = fmu_dir / f"{fmu}.fmu"
    variables = {v.name: v for v in read_model_description(str(path)).modelVariables}
    outcomes = []

    @settings(max_examples=EXAMPLES, deadline=None, suppress_health_check=[HealthCheck.too_slow], database=None)
    @given(case=_case({n: v for n, v in variables.items() if v.type == "Float64"}))
    def run(case: tuple[dict, dict, float, bool]) -> None:
        host = Fmi3Host(path, f"fuzz_{fmu}")
        try:
            outcomes.append(_steps_or_refuses(host, case, variables))
        finally:
            host.close()

    run()
    assert len(outcomes) >= EXAMPLES and {"refused", "stepped"} <= set(outcomes)  # both ways were taken
    host = Fmi3Host(path, f"after_fuzz_{fmu}")  # and the next instance still works
    try:
        assert _steps_or_refuses(host, ({}, {}, 0.01, False), variables) == "stepped"
    finally:
        host.close()


# -- call sequences: every get and set type on any value reference, state bytes, calls out of order --
FMI2_FATAL = 4
_CALLS = ("getReal", "getInteger", "getBoolean", "getString", "setReal", "setInteger", "setBoolean", "setString")
_STATE_BYTES = st.one_of(
    st.binary(max_size=64),
    st.just(b""),
    st.just(b"[" * 5000),
    st.just(b'{"fmu": "x", "values": ' + b"9" * 5000 + b"}"),
    st.sampled_from([b'{"fmu": "NMPC"}', b'{"values": {}}', b"null", b'{"fmu": "StewartPlatform", "values": NaN}']),
)


@st.composite
def _sequence(draw: st.DrawFn, references: list[int]) -> list[tuple]:
    calls = []
    for _ in range(draw(st.integers(1, 8))):
        kind = draw(st.sampled_from(["access", "access", "state", "step", "exit", "saved"]))
        if kind == "access":
            reference = draw(st.one_of(st.sampled_from(references), st.integers(0, 2**32 - 1)))
            value = draw(st.one_of(_REALS, st.integers(-(2**31), 2**31 - 1), st.booleans(), st.text(max_size=4)))
            calls.append(("access", draw(st.sampled_from(_CALLS)), reference, value))
        elif kind == "state":
            calls.append(("state", draw(_STATE_BYTES)))
        elif kind == "step":
            calls.append(("step", draw(_STEPS)))
        else:
            calls.append((kind,))
    return calls


def _do(host: FmuHost, call: tuple) -> None:
    slave = host.slave
    if call[0] == "access":
        _, name, reference, value = call
        if name.startswith("get"):
            getattr(slave, name)([reference])
        else:  # fmpy converts the value to the call's C type, or refuses it before the FMU
            try:
                typed = {"setReal": float, "setInteger": int, "setBoolean": bool, "setString": str}[name](value)
                if name == "setString":
                    typed = typed.encode("utf-8", "replace").decode("utf-8")
                if name == "setInteger" and not -(2**31) <= typed < 2**31:
                    return
            except (ValueError, OverflowError, TypeError):
                return
            getattr(slave, name)([reference], [typed])
    elif call[0] == "state":
        slave.setFMUstate(slave.deSerializeFMUstate(call[1]))
    elif call[0] == "step":
        slave.doStep(0.0, call[1])
    elif call[0] == "exit":
        slave.exitInitializationMode()
    else:  # a state this instance saved, serialized and read back
        slave.setFMUstate(slave.deSerializeFMUstate(slave.serializeFMUstate(slave.getFMUstate())))


@pytest.mark.parametrize("logging_on", [True, False], ids=["logging-on", "logging-off"])
@pytest.mark.parametrize("fmu", FMUS)
def test_random_call_sequences_never_crash_or_go_fatal(fmu: str, logging_on: bool, unzipped: dict) -> None:
    path, folder, variables = unzipped[fmu]
    references = sorted(v.valueReference for v in variables.values())

    @settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow], database=None)
    @given(calls=_sequence(references), initialize_first=st.booleans())
    def run(calls: list[tuple], initialize_first: bool) -> None:
        host = FmuHost(Path(path), f"calls_{fmu}", unzip_dir=folder, logging_on=logging_on)
        try:
            host.enter_initialization()
            host.set(**_sensible_inputs(variables))
            if initialize_first:
                host.slave.exitInitializationMode()
            for call in calls:
                seen = len(host.messages)
                try:
                    _do(host, call)
                except FMICallException as error:
                    # Logging on or off, an error is fmi2Error (never fatal) and its message reaches the host.
                    assert error.status == FMI2_ERROR, (call, error.status, host.messages[seen:])
                    assert any(status >= FMI2_ERROR for status, _ in host.messages[seen:]), call
            # Still usable: a state of its own round-trips.
            _do(host, ("saved",))
        finally:
            host.close()

    run()
