"""A small FMI host on fmpy: one FMU instance (FMI 2.0, or 3.0 behind FMI 2.0's calls), variables by name, logs kept.

The master algorithm runs each component through one; the tests use it to drive single FMUs.
"""

from __future__ import annotations

import tempfile
from ctypes import byref
from pathlib import Path
from typing import Any

from fmpy import calloc, free  # the C allocator fmpy itself uses
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
    fmi2Error,
    fmi2Warning,
)
from fmpy.logging import addLoggerProxy

from stewart_fmu.cosim.components import read_description
from stewart_fmu.cosim.fmi3_slave import Fmi3AsFmi2, fmi2_type
from stewart_fmu.cosim.ssp import ScenarioError
from stewart_fmu.cosim.unpacking import unpack

__all__ = ["FMICallException", "FmuHost"]

# fmpy's native logger proxy (which formats the variadic message) keeps one Python logger per
# process, so all hosts share one callbacks struct and the messages are routed by instance name.
_HOSTS: dict[str, FmuHost] = {}


def _route(env: Any, name: bytes, status: int, category: bytes, message: bytes) -> None:
    host = _HOSTS.get(name.decode("utf-8", "replace"))
    if host is not None:
        host.messages.append((status, message.decode("utf-8", "replace")))


_CALLBACKS = fmi2CallbackFunctions()
_CALLBACKS.logger = fmi2CallbackLoggerTYPE(_route)
_CALLBACKS.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
_CALLBACKS.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
addLoggerProxy(byref(_CALLBACKS))


NOT_RUN = ("sources", "documentation")
"""An FMU's folders that no instance reads (C sources to build it, its documentation): left
packed (a native NMPC's sources are 2.7 MB of its 6 MB)."""


class InstantiationError(ScenarioError):
    """An FMU that refused to instantiate (a wrong GUID, a missing binary, no Python for a PythonFMU FMU)."""


class FmuHost:
    """One FMU instance: set variables by name, step, read outputs, keep every log message."""

    def __init__(
        self, fmu: Path, instance_name: str = "instance", unzip_dir: str | None = None, logging_on: bool = True
    ) -> None:
        self.description = read_description(Path(fmu))
        if unzip_dir is None:
            unzip_dir = tempfile.mkdtemp(prefix="stewart_fmu_")
            unpack(Path(fmu), Path(unzip_dir), skip=NOT_RUN)
        self.unzip_dir = unzip_dir
        self.variables = {v.name: v for v in self.description.modelVariables}
        self.messages: list[tuple[int, str]] = []
        base, count = instance_name, 1
        while instance_name in _HOSTS:  # routing needs unique names (several runs in one process)
            count += 1
            instance_name = f"{base}#{count}"
        _HOSTS[instance_name] = self
        self.instance_name = instance_name
        fmi3 = self.description.fmiVersion.startswith("3")
        guid, identifier = self.description.guid, self.description.coSimulation.modelIdentifier
        self.slave: FMU2Slave | Fmi3AsFmi2
        if fmi3:  # (its messages come to this host directly, not through the shared FMI 2.0 callbacks)
            log = self.messages.append
            self.slave = Fmi3AsFmi2(guid, self.unzip_dir, identifier, instance_name, lambda *entry: log(entry))
        else:
            self.slave = FMU2Slave(
                guid=guid, unzipDirectory=self.unzip_dir, modelIdentifier=identifier, instanceName=instance_name
            )
        try:
            if fmi3:
                self.slave.instantiate(loggingOn=logging_on)
            else:
                self.slave.instantiate(callbacks=_CALLBACKS, loggingOn=logging_on)
        except Exception:  # noqa: BLE001 - fmpy raises a bare Exception, saying nothing of why
            _HOSTS.pop(instance_name, None)
            logged = "; ".join(text for _, text in self.messages) or "it logged nothing"
            call = "fmi3InstantiateCoSimulation" if fmi3 else "fmi2Instantiate"
            raise InstantiationError(f"{fmu}: {call} failed ({logged})") from None

    def errors(self) -> list[str]:
        """Messages logged with status fmi2Error or worse."""
        return [text for status, text in self.messages if status >= fmi2Error]

    def warnings(self) -> list[str]:
        """Messages logged with status fmi2Warning."""
        return [text for status, text in self.messages if status == fmi2Warning]

    def set(self, **values: Any) -> None:
        """Set variables by name (Real, Integer, Boolean or String, as the FMU declares them)."""
        for name, value in values.items():
            variable = self.variables[name]
            reference = [variable.valueReference]
            kind = fmi2_type(variable.type)
            if kind == "Boolean":
                self.slave.setBoolean(reference, [bool(value)])
            elif kind == "String":
                self.slave.setString(reference, [value])
            elif kind in ("Integer", "Enumeration"):
                self.slave.setInteger(reference, [int(value)])
            else:
                self.slave.setReal(reference, [float(value)])

    def get(self, *names: str) -> list[float]:
        """Values of Real variables by name."""
        return self.slave.getReal([self.variables[name].valueReference for name in names])

    def initialize(self, start_time: float = 0.0, stop_time: float | None = None, /, **parameters: Any) -> None:
        """Set up the experiment, set ``parameters`` in initialization mode, leave it.

        The times (s) are positional only, so that an FMU's own ``start_time`` parameter can be set.
        """
        self.enter_initialization(start_time, stop_time, **parameters)
        self.slave.exitInitializationMode()

    def enter_initialization(
        self, start_time: float = 0.0, stop_time: float | None = None, /, **parameters: Any
    ) -> None:
        """Set up the experiment, enter initialization mode and set ``parameters`` there (times positional only)."""
        self.slave.setupExperiment(startTime=start_time, stopTime=stop_time)
        self.slave.enterInitializationMode()
        self.set(**parameters)

    def close(self) -> None:
        """Terminate (errors ignored) and free the instance."""
        try:
            self.slave.terminate()
        except FMICallException:
            pass
        self.slave.freeInstance()
        _HOSTS.pop(self.instance_name, None)
