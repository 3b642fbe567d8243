"""Every FMU follows FMI's state machine, as the Reference FMUs check it, and stays usable after a refused call.

Each PythonFMU FMU and the native plant (FMI 2.0), and the native plant as FMI 3.0: a wrong GUID,
invalid UTF-8, a step at the wrong time, calls out of sequence, random call sequences against a
model of the standard's state machine, and memory that stays flat over instances made and freed.
"""

from __future__ import annotations

import ctypes
import gc
import os
import sys
import tracemalloc
import zipfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import fmpy
import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave, fmi2Error
from fmpy.fmi3 import FMU3Slave
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from stewart_fmu.cosim.host import FmuHost, InstantiationError
from stewart_fmu.model.platform import HOME_POSE, StewartPlatformModel
from stewart_fmu.names import LEG_NAMES, POSE_NAMES, REFERENCE_POSE_NAMES

FMI2_FMUS = (
    "StewartPlatform",
    "Trajectory",
    "Disturbance",
    "Sensors",
    "PID",
    "NMPC",
    "StewartPlatformNative",
    "NMPCNative",
)
STEP = 0.01


def _valid_inputs(name: str) -> dict[str, float]:
    """Inputs every step of the FMU accepts (the start values of the controllers' are no reachable pose)."""
    home = dict(zip(POSE_NAMES, HOME_POSE, strict=True))
    if name in ("NMPC", "NMPCNative"):
        return {**{f"{k}_ref": v for k, v in home.items()}, **home}
    if name == "PID":
        legs = StewartPlatformModel().leg_lengths(HOME_POSE)
        return {**dict(zip(REFERENCE_POSE_NAMES, HOME_POSE, strict=True)), **dict(zip(LEG_NAMES, legs, strict=True))}
    return {}


def _an_input(host: FmuHost) -> str | None:
    return next((v.name for v in host.description.modelVariables if v.causality == "input"), None)


def _an_output(host: FmuHost) -> str:
    return next(v.name for v in host.description.modelVariables if v.causality == "output")


@pytest.fixture(scope="module")
def fmus(fmu_dir: Path) -> dict[str, Path]:
    found = {name: fmu_dir / f"{name}.fmu" for name in (*FMI2_FMUS, "StewartPlatformNative3")}
    return {name: path for name, path in found.items() if path.is_file()}


def _host(fmus: dict[str, Path], name: str) -> FmuHost:
    if name not in fmus:
        pytest.skip(f"{name}.fmu is not built here (no C compiler)")
    return FmuHost(fmus[name], f"sm_{name}")


def _status(call) -> int:  # noqa: ANN001 - any FMI call
    try:
        call()
    except FMICallException as error:
        return error.status
    return 0


@pytest.mark.parametrize("name", FMI2_FMUS)
def test_a_wrong_guid_is_refused(fmus: dict[str, Path], name: str, tmp_path: Path) -> None:
    # Before, the PythonFMU FMUs instantiated whatever GUID the host gave.
    if name not in fmus:
        pytest.skip("not built here")
    impostor = tmp_path / f"{name}.fmu"  # the same binary, a description with another GUID
    wrong = "{00000000-0000-0000-0000-000000000000}"
    with zipfile.ZipFile(fmus[name]) as source, zipfile.ZipFile(impostor, "w") as target:
        for item in source.infolist():
            data = source.read(item)
            if item.filename == "modelDescription.xml":
                guid = read_model_description(str(fmus[name])).guid
                data = data.replace(guid.encode(), wrong.encode())
            target.writestr(item, data)
    with pytest.raises(InstantiationError, match=r"fmi2Instantiate failed \(fmi2Instantiate: .*GUID"):
        FmuHost(impostor, "wrong_guid")


def test_a_wrong_instantiation_token_is_refused_in_fmi3(fmus: dict[str, Path]) -> None:
    if "StewartPlatformNative3" not in fmus:
        pytest.skip("not built here")
    path = fmus["StewartPlatformNative3"]
    slave = FMU3Slave(
        guid="{00000000-0000-0000-0000-000000000000}",
        unzipDirectory=fmpy.extract(str(path)),
        modelIdentifier="StewartPlatformNative3",
        instanceName="wrong_token",
    )
    with pytest.raises(Exception, match="Failed to instantiate"):
        slave.instantiate()


def test_invalid_utf8_in_a_string_is_an_error_and_the_instance_stays_usable(fmus: dict[str, Path]) -> None:
    # Before, PythonFMU failed to decode it: fmi2Fatal, and a dead instance.
    host = _host(fmus, "Trajectory")
    try:
        host.slave.setupExperiment(startTime=0.0)
        host.slave.enterInitializationMode()
        reference = (ctypes.c_uint * 1)(host.variables["trajectory"].valueReference)
        bad = (ctypes.c_char_p * 1)(b"circ\xffle")
        assert _status(lambda: host.slave.fmi2SetString(host.slave.component, reference, 1, bad)) == fmi2Error
        assert "not UTF-8 (byte 0xff at offset 4)" in host.errors()[-1]
        host.set(trajectory="eight")
        host.slave.exitInitializationMode()
        host.slave.doStep(0.0, STEP)
        assert host.get("x_ref")[0] != 0.0
    finally:
        host.close()


@pytest.mark.parametrize("name", FMI2_FMUS)
@pytest.mark.parametrize("start", [float("nan"), float("inf"), -5.0, 0.05])
def test_a_step_that_does_not_start_where_the_last_ended_is_refused(
    fmus: dict[str, Path], name: str, start: float
) -> None:
    host = _host(fmus, name)
    try:
        host.initialize(0.0, 1.0, **_valid_inputs(name))
        host.slave.doStep(0.0, STEP)
        assert _status(lambda: host.slave.doStep(start, STEP)) == fmi2Error
        assert "currentCommunicationPoint" in host.errors()[-1]
        host.slave.doStep(STEP, STEP)  # the right one still goes
        assert _status(lambda: host.slave.doStep(2 * STEP, 1.0)) == fmi2Error  # past the stop time, 1 s
        assert "stop time" in host.errors()[-1]
    finally:
        host.close()


@pytest.mark.parametrize("name", FMI2_FMUS)
def test_after_terminate_nothing_is_set_or_stepped(fmus: dict[str, Path], name: str) -> None:
    host = _host(fmus, name)
    try:
        host.initialize(0.0, None, **_valid_inputs(name))
        host.slave.doStep(0.0, STEP)
        host.slave.terminate()
        variable = host.variables[_an_input(host) or _an_output(host)]
        assert _status(lambda: host.slave.setReal([variable.valueReference], [0.0])) == fmi2Error
        assert "not allowed now: the FMU is terminated" in host.errors()[-1]
        assert _status(lambda: host.slave.doStep(STEP, STEP)) == fmi2Error
        host.get(_an_output(host))  # outputs may still be read
    finally:
        host.close()


# -- random call sequences against a model of the state machine ----------------------------------
CALLS = ("setup", "enter", "exit", "step", "late step", "terminate", "get", "set", "state", "reset")


@dataclass
class _Model:
    """FMI 2.0's co-simulation state machine, as the Reference FMUs' masks give it."""

    phase: str = "instantiated"
    time: float = 0.0

    def expect(self, call: str, settable: bool) -> bool:
        """Whether ``call`` must succeed now; the model moves on as it does."""
        phase = self.phase
        allowed = {
            "setup": phase == "instantiated",
            "enter": phase == "instantiated",
            "exit": phase == "initialization",
            "step": phase == "stepping",
            "late step": False,
            "terminate": phase == "stepping",
            "get": phase in ("initialization", "stepping", "terminated"),
            "set": settable and phase in ("instantiated", "initialization", "stepping"),
            "state": True,
            "reset": True,
        }[call]
        if allowed:
            self.phase = {
                "enter": "initialization",
                "exit": "stepping",
                "terminate": "terminated",
                "reset": "instantiated",
            }.get(call, phase)
            self.time = {"step": self.time + STEP, "reset": 0.0, "setup": 0.0}.get(call, self.time)
        return allowed


def _do(host: FmuHost, name: str, call: str, now: float) -> int:
    slave = host.slave
    inputs = _valid_inputs(name)
    if call == "setup":
        return _status(lambda: slave.setupExperiment(startTime=0.0))
    if call == "enter":
        return _status(slave.enterInitializationMode)
    if call == "exit":
        return _status(slave.exitInitializationMode)
    if call == "step":
        return _status(lambda: slave.doStep(now, STEP))
    if call == "late step":
        return _status(lambda: slave.doStep(now + 3 * STEP, STEP))
    if call == "terminate":
        return _status(slave.terminate)
    if call == "get":
        return _status(lambda: host.get(_an_output(host)))
    if call == "set":
        variable = host.variables[_an_input(host)]
        return _status(lambda: slave.setReal([variable.valueReference], [inputs.get(variable.name, 0.0)]))
    if call == "state":
        return _status(lambda: slave.setFMUstate(slave.getFMUstate()))
    status = _status(slave.reset)  # reset: back to the start values, so the valid inputs again
    if status == 0 and inputs:
        host.set(**inputs)
    return status


@pytest.mark.parametrize("name", FMI2_FMUS)
@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(calls=st.lists(st.sampled_from(CALLS), min_size=1, max_size=10))
def test_random_call_sequences_follow_the_state_machine(fmus: dict[str, Path], name: str, calls: list[str]) -> None:
    host = _host(fmus, name)
    model = _Model()
    try:
        if _valid_inputs(name):
            host.set(**_valid_inputs(name))
        settable = _an_input(host) is not None
        for call in calls:
            before, now = model.phase, model.time
            must = model.expect(call, settable)
            if call == "set" and not settable:
                continue
            status = _do(host, name, call, now)
            assert (status == 0) == must, (name, calls, call, before, status, host.messages[-1:])
            if not must:
                assert status == fmi2Error, (call, status)  # refused, never fmi2Fatal
        # Wherever it ended, the instance is usable: a reset and a whole run of two steps work.
        host.slave.reset()
        host.initialize(0.0, None, **_valid_inputs(name))
        host.slave.doStep(0.0, STEP)
        host.slave.doStep(STEP, STEP)
    finally:
        host.close()


# -- memory over instances made and freed ---------------------------------------------------------
def _resident() -> int:
    gc.collect()
    return int(Path("/proc/self/statm").read_text().split()[1]) * os.sysconf("SC_PAGE_SIZE")


def _cycles(
    fmus: dict[str, Path], tmp_path: Path, name: str, parameters: dict[str, float] | None = None
) -> Callable[[int], None]:
    """``cycles(n)``: make, initialize and free ``n`` instances of the FMU ``name``, one after the other."""
    folder = tmp_path / "unpacked"
    fmpy.extract(str(fmus[name]), str(folder))
    inputs = _valid_inputs(name)

    def cycles(count: int) -> None:
        for _ in range(count):
            host = FmuHost(fmus[name], "cycle", unzip_dir=str(folder), logging_on=False)
            if parameters:
                host.set(**parameters)
            host.initialize(0.0, None, **inputs)
            host.close()

    return cycles


@pytest.mark.parametrize("name", ["Trajectory", "Disturbance"])
def test_instances_made_and_freed_keep_no_python_objects(fmus: dict[str, Path], tmp_path: Path, name: str) -> None:
    # PythonFMU 0.7.0 runs the entry script at each instantiation and keeps what it finds there.
    # Before, a script that defined the class kept 24 to 42 kB per cycle, and one that imported it
    # 1.2 to 2.8 kB (the reprs of its MRO, the resources folder's sys.path string): 1150 bytes of
    # Python objects a cycle for the Disturbance. Counted with tracemalloc, which is exact; the
    # process's resident memory also moves with the allocator's pools, so it gets a loose bound.
    # (300 cycles measured, not more: tracemalloc makes each take 0.1 to 0.2 s, and the leaks it is
    # for, 1 to 42 kB a cycle, are 4 to 160 times the bound.)
    cycles, count = _cycles(fmus, tmp_path, name), 300
    cycles(100)  # the first instances load the libraries and fill the caches and pools
    start, entries = _resident(), len(sys.path)
    tracemalloc.start()
    try:
        before = tracemalloc.get_traced_memory()[0]
        cycles(count)
        gc.collect()
        kept = tracemalloc.get_traced_memory()[0] - before
    finally:
        tracemalloc.stop()
    assert kept < count * 256, f"{kept / count:.0f} bytes of Python objects per cycle"
    assert _resident() - start < count * 4096  # tracemalloc's own records included
    assert len(sys.path) == entries  # the resources folder is on it once


@pytest.mark.parametrize(
    ("name", "parameters"),
    [("StewartPlatform", None), ("Sensors", None), ("PID", None), ("NMPC", {"horizon": 2})],
)
def test_instances_made_and_freed_keep_the_resident_memory_flat(
    fmus: dict[str, Path], tmp_path: Path, name: str, parameters: dict[str, float] | None
) -> None:
    # The FMUs whose cycles tracemalloc makes 3 to 40 times slower (the plant, the PID and the
    # NMPC load compiled CasADi functions per instance; the NMPC builds its QPs and DAQP solvers
    # around them, of the same kinds at any horizon: 2 keeps a cycle at 50 ms), measured by their
    # resident memory: after the warm-up, 0 to 61 bytes a cycle in most blocks of 200, and now and
    # then a step of the allocator's pools (up to 270 kB, also with the native twins). The plant
    # and the PID built the model symbolically per instance before: 2 kB a cycle over the
    # plant's first 500 cycles.
    cycles = _cycles(fmus, tmp_path, name, parameters)
    cycles(300)
    start = _resident()
    cycles(1000)
    grown = _resident() - start
    assert grown < 1000 * 1024, f"{grown / 1000:.0f} bytes per cycle"


def test_messages_logged_leave_no_memory_behind(fmus: dict[str, Path]) -> None:
    # PythonFMU 0.7.0's library keeps a reference to each message's text: before, every refused
    # step of the PID kept 466 bytes. The host's own list of messages is emptied before measuring.
    host = FmuHost(fmus["PID"], "messages", logging_on=False)
    try:
        host.initialize(0.0, None, **_valid_inputs("PID"))
        host.set(**{REFERENCE_POSE_NAMES[0]: 5.0})  # unreachable: every step is refused with a message

        def refused() -> int:
            return _status(lambda: host.slave.doStep(0.0, STEP))

        for _ in range(300):
            assert refused() == fmi2Error
        host.messages.clear()
        gc.collect()
        tracemalloc.start()
        try:
            before = tracemalloc.get_traced_memory()[0]
            for _ in range(3000):
                refused()
            texts = {text for _, text in host.messages}
            count = len(host.messages)
            host.messages.clear()
            gc.collect()
            grown = tracemalloc.get_traced_memory()[0] - before
        finally:
            tracemalloc.stop()
        assert count == 3000 and len(texts) == 1 and "outside the stroke" in texts.pop()  # every message intact
        assert grown < 3000 * 64, f"{grown / 3000:.0f} bytes per message"
    finally:
        host.close()


def test_the_native_plant_frees_the_states_the_host_left_at_free_instance(fmus: dict[str, Path]) -> None:
    # Before, each FMU state the host did not free stayed allocated after fmi2FreeInstance (1.5 kB each).
    if "StewartPlatformNative" not in fmus:
        pytest.skip("not built here")
    path = fmus["StewartPlatformNative"]
    description = read_model_description(str(path))
    unzipped = fmpy.extract(str(path))

    def cycle() -> None:
        slave = FMU2Slave(
            guid=description.guid,
            unzipDirectory=unzipped,
            modelIdentifier=description.coSimulation.modelIdentifier,
            instanceName="states",
        )
        slave.instantiate(loggingOn=False)
        for _ in range(20):
            slave.getFMUstate()
        slave.freeInstance()

    for _ in range(20):
        cycle()
    start = _resident()
    for _ in range(400):
        cycle()
    grown = _resident() - start
    assert grown < 400 * 20 * 1500 / 10, f"{grown / 400:.0f} bytes per instance of 20 states"


def test_the_fmi3_plant_follows_its_state_machine(fmus: dict[str, Path]) -> None:
    if "StewartPlatformNative3" not in fmus:
        pytest.skip("not built here")
    from conftest import Fmi3Host

    host = Fmi3Host(fmus["StewartPlatformNative3"], "sm3")
    try:
        assert _status(lambda: host.slave.doStep(0.0, STEP)) == fmi2Error  # not initialized
        host.slave.enterInitializationMode(startTime=0.0, stopTime=1.0)
        assert _status(lambda: host.slave.doStep(0.0, STEP)) == fmi2Error  # in initialization mode
        host.slave.exitInitializationMode()
        host.slave.doStep(0.0, STEP)
        assert _status(lambda: host.slave.doStep(0.5, STEP)) == fmi2Error
        assert "currentCommunicationPoint" in host.errors()[-1]
        assert _status(lambda: host.slave.doStep(STEP, 2.0)) == fmi2Error  # past the stop time
        host.slave.doStep(STEP, STEP)
        assert np.isclose(host.get("time")[0], 2 * STEP)
        host.slave.terminate()
        assert _status(lambda: host.slave.doStep(2 * STEP, STEP)) == fmi2Error
        assert _status(host.slave.terminate) == fmi2Error
    finally:
        host.close()
