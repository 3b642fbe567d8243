"""FMU state: get/set and serialize/deserialize restore the whole internal state of every FMU."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from stewart_fmu.controllers import PID_SCENARIO_KD
from stewart_fmu.cosim.host import FmuHost
from stewart_fmu.names import (
    FORCE_NAMES,
    LEG_NAMES,
    LEG_RATE_NAMES,
    POSE_NAMES,
    RATE_NAMES,
    REFERENCE_POSE_NAMES,
    REFERENCE_RATE_NAMES,
)

H = 0.01


class _Loop:
    """Trajectory, a controller and the plant stepped in Gauss-Seidel order through FmuHost."""

    def __init__(self, fmu_dir: Path, controller: str) -> None:
        self.hosts = {
            "trajectory": FmuHost(fmu_dir / "Trajectory.fmu", f"state_trajectory_{controller}"),
            "controller": FmuHost(fmu_dir / f"{controller}.fmu", f"state_{controller}"),
            "platform": FmuHost(fmu_dir / "StewartPlatform.fmu", f"state_platform_{controller}"),
        }
        self.hosts["trajectory"].initialize(trajectory="circle_osc")
        self.hosts["controller"].initialize(**({"kd": PID_SCENARIO_KD} if controller == "PID" else {}))
        self.hosts["platform"].initialize()
        if controller == "PID":
            self.references = REFERENCE_POSE_NAMES
            self.measured = LEG_NAMES + LEG_RATE_NAMES
        else:
            self.references = REFERENCE_POSE_NAMES + REFERENCE_RATE_NAMES
            self.measured = POSE_NAMES + RATE_NAMES

    def run(self, start_step: int, end_step: int) -> np.ndarray:
        """Step from ``start_step * h`` to ``end_step * h``; the plant's pose after each step."""
        trajectory, controller, platform = (self.hosts[k] for k in ("trajectory", "controller", "platform"))
        poses = []
        for k in range(start_step, end_step):
            trajectory.slave.doStep(k * H, H)
            controller.set(**dict(zip(self.references, trajectory.get(*self.references), strict=True)))
            controller.set(**dict(zip(self.measured, platform.get(*self.measured), strict=True)))
            controller.slave.doStep(k * H, H)
            platform.set(**dict(zip(FORCE_NAMES, controller.get(*FORCE_NAMES), strict=True)))
            platform.slave.doStep(k * H, H)
            poses.append(platform.get(*POSE_NAMES) + controller.get(*FORCE_NAMES))
        return np.array(poses)

    def close(self) -> None:
        for host in self.hosts.values():
            host.close()


@pytest.mark.parametrize(("controller", "save_step", "end_step"), [("PID", 500, 1000), ("NMPC", 50, 100)])
def test_restored_state_repeats_the_run_exactly(fmu_dir: Path, controller: str, save_step: int, end_step: int) -> None:
    loop = _Loop(fmu_dir, controller)
    try:
        loop.run(0, save_step)
        saved = {name: host.slave.getFMUstate() for name, host in loop.hosts.items()}
        serialized = {name: host.slave.serializeFMUstate(saved[name]) for name, host in loop.hosts.items()}
        first = loop.run(save_step, end_step)
        for name, host in loop.hosts.items():
            host.slave.setFMUstate(saved[name])
        again = loop.run(save_step, end_step)
        for name, host in loop.hosts.items():
            host.slave.setFMUstate(host.slave.deSerializeFMUstate(serialized[name]))
        from_bytes = loop.run(save_step, end_step)
        for name, host in loop.hosts.items():
            host.slave.freeFMUstate(saved[name])
    finally:
        loop.close()
    assert np.abs(first[-1, :3] - first[0, :3]).max() > 0.01  # the platform moved after the save
    assert np.array_equal(first, again)
    assert np.array_equal(first, from_bytes)


def test_state_of_one_plant_restores_into_another_instance(fmu_dir: Path) -> None:
    source = FmuHost(fmu_dir / "StewartPlatform.fmu", "state_source")
    target = FmuHost(fmu_dir / "StewartPlatform.fmu", "state_target")
    try:
        for host in (source, target):
            host.initialize()
        source.set(**dict.fromkeys(FORCE_NAMES, 4.5))
        for k in range(20):
            source.slave.doStep(k * H, H)
        blob = source.slave.serializeFMUstate(source.slave.getFMUstate())
        target.slave.setFMUstate(target.slave.deSerializeFMUstate(blob))
        for host in (source, target):
            host.slave.doStep(20 * H, H)
        assert source.get(*POSE_NAMES, *LEG_NAMES) == target.get(*POSE_NAMES, *LEG_NAMES)
        assert source.get("z")[0] > 0.5 + 1e-4
    finally:
        source.close()
        target.close()
