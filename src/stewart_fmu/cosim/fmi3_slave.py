"""An FMI 3.0 co-simulation FMU behind the FMI 2.0 calls the host and the master make.

fmpy's ``FMU3Slave`` names its calls by FMI 3.0's types (``getFloat64``, ``getInt32``) and
takes the experiment's times in ``enterInitializationMode``; :class:`Fmi3AsFmi2` offers
``getReal``, ``setupExperiment`` and the rest, so that one host runs both versions.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

from fmpy.fmi3 import FMU3Slave

FMI2_TYPE_NAMES = {
    "Float64": "Real",
    "Float32": "Real",
    "Int32": "Integer",
    "Int16": "Integer",
    "Int8": "Integer",
    "UInt32": "Integer",
    "UInt16": "Integer",
    "UInt8": "Integer",
}
"""FMI 3.0's variable types, by the FMI 2.0 (and SSP) type a value of theirs is."""


def fmi2_type(name: str) -> str:
    """The FMI 2.0 type name of an FMI 2.0 or 3.0 variable type (``Float64`` -> ``Real``)."""
    return FMI2_TYPE_NAMES.get(name, name)


class Fmi3AsFmi2:
    """One FMI 3.0 co-simulation instance with FMI 2.0's call names.

    Parameters
    ----------
    guid, unzip_directory, model_identifier, instance_name : str
        As for fmpy's ``FMU3Slave`` (the instantiation token is FMI 2.0's GUID).
    log : callable
        Receives ``(status, message)`` of every message the FMU logs.

    """

    def __init__(
        self,
        guid: str,
        unzip_directory: str,
        model_identifier: str,
        instance_name: str,
        log: Callable[[int, str], None],
    ) -> None:
        self._slave = FMU3Slave(
            guid=guid, unzipDirectory=unzip_directory, modelIdentifier=model_identifier, instanceName=instance_name
        )
        self._log = log
        self._times: tuple[float, float | None] = (0.0, None)

    def _message(self, environment: object, status: int, category: bytes, message: bytes) -> None:
        self._log(int(status), message.decode("utf-8", "replace"))

    def instantiate(self, loggingOn: bool = True) -> None:  # noqa: N803 - fmpy's name
        """``fmi3InstantiateCoSimulation``, its messages to the log."""
        self._slave.instantiate(loggingOn=loggingOn, logMessage=self._message)

    def setupExperiment(self, startTime: float = 0.0, stopTime: float | None = None) -> None:  # noqa: N803
        """Keep the experiment's times for ``enterInitializationMode`` (FMI 3.0 has no such call)."""
        self._times = (startTime, stopTime)

    def enterInitializationMode(self) -> None:
        """Enter initialization mode with the times ``setupExperiment`` kept."""
        start, stop = self._times
        self._slave.enterInitializationMode(startTime=start, stopTime=stop)

    def exitInitializationMode(self) -> None:
        """Leave initialization mode."""
        self._slave.exitInitializationMode()

    def doStep(self, currentCommunicationPoint: float, communicationStepSize: float) -> None:  # noqa: N803
        """Step from ``currentCommunicationPoint`` by ``communicationStepSize`` (s)."""
        self._slave.doStep(currentCommunicationPoint, communicationStepSize)

    def getReal(self, references: Sequence[int]) -> list[float]:
        """Float64 values."""
        return self._slave.getFloat64(list(references))

    def setReal(self, references: Sequence[int], values: Sequence[float]) -> None:
        """Set Float64 values."""
        self._slave.setFloat64(list(references), list(values))

    def getInteger(self, references: Sequence[int]) -> list[int]:
        """Int32 values."""
        return self._slave.getInt32(list(references))

    def setInteger(self, references: Sequence[int], values: Sequence[int]) -> None:
        """Set Int32 values."""
        self._slave.setInt32(list(references), list(values))

    def getBoolean(self, references: Sequence[int]) -> list[bool]:
        """Boolean values."""
        return self._slave.getBoolean(list(references))

    def setBoolean(self, references: Sequence[int], values: Sequence[bool]) -> None:
        """Set Boolean values."""
        self._slave.setBoolean(list(references), list(values))

    def setString(self, references: Sequence[int], values: Sequence[str]) -> None:
        """Set String values."""
        self._slave.setString(list(references), list(values))

    def terminate(self) -> None:
        """Terminate the instance."""
        self._slave.terminate()

    def freeInstance(self) -> None:
        """Free the instance."""
        self._slave.freeInstance()
