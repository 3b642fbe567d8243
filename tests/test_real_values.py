"""The master's buffered Real reads and writes give what fmpy's getReal and setReal give, errors included.

The native plant, FMI 2.0 (``fmi2GetReal`` on buffers made once) and FMI 3.0 (through its own
calls): the same values either way, a refused value is an error naming the variable, and the
instance and the buffers stay usable after it.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from conftest import expect_fmi2_error

from stewart_fmu.cosim.host import FmuHost
from stewart_fmu.cosim.real_values import RealValues
from stewart_fmu.names import FORCE_NAMES, POSE_NAMES, RATE_NAMES


@pytest.mark.parametrize("fmu", ["StewartPlatformNative", "StewartPlatformNative3", "StewartPlatform"])
def test_buffered_reals_read_and_write_as_fmpy_does(fmu_dir: Path, fmu: str) -> None:
    path = fmu_dir / f"{fmu}.fmu"
    if not path.is_file():
        pytest.skip(f"{path.name} is not built here (no C compiler)")
    host = FmuHost(path, f"real_values_{fmu}")
    try:
        host.initialize()
        references = [host.variables[name].valueReference for name in FORCE_NAMES]
        outputs = RealValues(host.slave, [host.variables[name].valueReference for name in (*POSE_NAMES, *RATE_NAMES)])
        forces = RealValues(host.slave, references)
        assert np.array_equal(outputs.get(), host.get(*POSE_NAMES, *RATE_NAMES))
        pushes = np.array([3.0, 4.1, 3.5, 4.4, 3.2, 4.0])
        forces.set(pushes)
        assert host.get(*FORCE_NAMES) == pushes.tolist()
        host.slave.doStep(0.0, 0.01)
        moved = outputs.get().copy()
        assert np.array_equal(moved, host.get(*POSE_NAMES, *RATE_NAMES))
        assert np.abs(moved[:6] - [0, 0, 0.5, 0, 0, 0]).max() > 0  # (it moved: the values are new ones)

        start = RealValues(host.slave, [host.variables["x0"].valueReference])
        expect_fmi2_error(host, lambda: start.set(np.array([0.01])), "x0")  # fixed after initialization
        unknown = RealValues(host.slave, [999])
        expect_fmi2_error(host, unknown.get, "999")
        forces.set(pushes[::-1])  # still usable, through the same buffers
        host.slave.doStep(0.01, 0.01)
        assert host.get(*FORCE_NAMES) == pushes[::-1].tolist()
        assert np.array_equal(outputs.get(), host.get(*POSE_NAMES, *RATE_NAMES))
    finally:
        host.close()


def test_no_references_read_nothing(fmu_dir: Path) -> None:
    host = FmuHost(fmu_dir / "StewartPlatform.fmu", "real_values_none")
    try:
        host.initialize()
        empty = RealValues(host.slave, [])
        assert empty.get().shape == (0,)
        empty.set(np.zeros(0))
    finally:
        host.close()
