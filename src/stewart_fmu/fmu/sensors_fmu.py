"""PythonFMU adapter of the sensors (:mod:`stewart_fmu.signals.sensors`).

Inputs are the plant's 24 outputs by their names, outputs the same names with ``_measured``.
Each step measures the inputs set for it, so in Gauss-Seidel order (sensors before the
controller) the controller reads the measurement of the plant's state of now. In
initialization mode the outputs are the inputs, without noise. Parameters are fixed after
initialization.
"""

from __future__ import annotations

from typing import Any

from stewart_fmu.fmu.base import CoreSlave
from stewart_fmu.fmu.variables import DeclaredGroup, Variable, declared_variables, group
from stewart_fmu.names import MEASURED_SUFFIX, PLANT_OUTPUT_NAMES, POSE_UNITS, RATE_UNITS
from stewart_fmu.signals.sensors import Sensors as Measurement
from stewart_fmu.signals.sensors import SensorSettings

MEASURED = tuple(f"{name}{MEASURED_SUFFIX}" for name in PLANT_OUTPUT_NAMES)
"""The outputs, one per input channel."""
_UNITS = (*POSE_UNITS, *RATE_UNITS, *["m"] * 6, *["m/s"] * 6)


def _variables() -> list[Variable]:
    return [
        *group(PLANT_OUTPUT_NAMES, "input", _UNITS, "True value of {name} (the plant's output)"),
        *group(MEASURED, "output", _UNITS, "Measured value ({name}): noise, resolution and delay applied"),
        *declared_variables(SensorSettings, tunable=False),
    ]


class Sensors(CoreSlave):
    """Sensors between the plant and a controller: seeded white noise, encoder resolution, delay."""

    description = "Sensors of the Stewart platform: white noise per channel, encoder resolution, sample delay"
    VARIABLES = tuple(_variables())
    CORE_NAME = "sensors"
    OUTPUTS_IN_INITIALIZATION = True

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.settings = DeclaredGroup(SensorSettings, self.values)

    def _make_core(self) -> Measurement:
        """Check the settings; nothing measured yet."""
        return Measurement(self.settings.read())

    def _outputs_in_initialization(self) -> None:
        """In initialization mode the outputs follow the inputs as they are set (no noise yet)."""
        if self._initializing:
            self.values.update({out: self.values[name] for name, out in zip(PLANT_OUTPUT_NAMES, MEASURED, strict=True)})

    def _step_core(self, core: Measurement, current_time: float, step_size: float) -> None:
        """Measure the inputs set for this step."""
        measured = core.measure([self.values[name] for name in PLANT_OUTPUT_NAMES], step_size)
        self.values.update(zip(MEASURED, (float(v) for v in measured), strict=True))
