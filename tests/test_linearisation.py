"""The linear model: against finite differences of the nonlinear step, the plant FMU's open-loop drift
at home (its unstable modes' growth rate), and the plant FMU's step for a small force."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
from scipy.io import loadmat

from stewart_fmu.cli import main
from stewart_fmu.cosim.host import FmuHost
from stewart_fmu.model.linearisation import linearise
from stewart_fmu.model.parameters import PlatformParameters
from stewart_fmu.model.plant import Plant
from stewart_fmu.model.platform import HOME_POSE, StewartPlatformModel
from stewart_fmu.names import FORCE_NAMES, POSE_NAMES, RATE_NAMES

STATE = POSE_NAMES + RATE_NAMES


@pytest.fixture(scope="module")
def home(model: StewartPlatformModel):
    return linearise(model)


def test_discrete_and_continuous_models_match_finite_differences(model: StewartPlatformModel) -> None:
    # At a moving, tilted state with forces other than the static ones.
    pose, rates = np.array([0.02, -0.01, 0.52, 0.05, -0.03, 0.1]), np.array([0.1, 0.05, -0.02, 0.2, -0.1, 0.3])
    forces = model.static_forces(pose) + np.array([1.0, -0.5, 0.3, 0.0, 0.8, -1.2])
    linear = linearise(model, pose, rates, forces)
    x0 = np.concatenate([pose, rates])

    def step(x: np.ndarray, f: np.ndarray) -> np.ndarray:
        plant = Plant(model, q0=x[:6], qd0=x[6:])
        return plant.step(f, 0.01)

    def rates_of(x: np.ndarray, f: np.ndarray) -> np.ndarray:
        return np.asarray(model.functions.ode(x, f, model.p)).ravel()

    for function, a, b, eps in (
        (step, linear.a_discrete, linear.b_discrete, 1e-6),
        (rates_of, linear.a, linear.b, 1e-6),
    ):
        a_fd = np.column_stack(
            [(function(x0 + eps * e, forces) - function(x0 - eps * e, forces)) / (2 * eps) for e in np.eye(12)]
        )
        b_fd = np.column_stack(
            [(function(x0, forces + eps * e) - function(x0, forces - eps * e)) / (2 * eps) for e in np.eye(6)]
        )
        assert np.abs(a - a_fd).max() < 1e-6 * max(1.0, np.abs(a).max()), np.abs(a - a_fd).max()
        assert np.abs(b - b_fd).max() < 1e-6 * max(1.0, np.abs(b).max())


def test_home_is_unstable_and_controllable_and_observable_from_the_legs(home) -> None:
    unstable = [m for m in home.modes() if m.unstable]
    assert unstable and unstable[0].eigenvalue.real > 0.5  # the platform on its legs tips over
    assert home.controllability_rank() == 12 and home.observability_rank() == 12
    assert np.allclose(home.y0[:6], HOME_POSE) and np.allclose(home.d, 0)
    assert home.observability_rank(outputs=("z",)) < 12  # one height alone does not see the tilt


def test_unstable_mode_grows_in_the_plant_fmu_at_the_eigenvalues_rate(home, fmu_dir: Path) -> None:
    # The plant FMU, open loop at home with the static forces, started a little along the most
    # unstable eigenvector: its offset grows at that eigenvalue's rate.
    mode = home.modes()[0]
    values, vectors = np.linalg.eig(home.a)
    vector = np.real(vectors[:, np.argmin(np.abs(values - mode.eigenvalue))])
    offset = 1e-5 * vector / np.abs(vector[:6]).max()
    start = home.x0 + offset
    host = FmuHost(fmu_dir / "StewartPlatform.fmu", "open_loop")
    try:
        host.initialize(**{f"{n}0": float(v) for n, v in zip(STATE, start, strict=True)})
        host.set(**dict(zip(FORCE_NAMES, home.u0, strict=True)))
        sizes = []
        for k in range(300):
            host.slave.doStep(k * 0.01, 0.01)
            sizes.append(np.linalg.norm(np.array(host.get(*STATE)) - home.x0))
    finally:
        host.close()
    growth = np.log(sizes[-1] / sizes[99]) / 2.0  # from t = 1 s to 3 s, once the faster modes have died out
    assert growth == pytest.approx(mode.eigenvalue.real, rel=0.03), (growth, mode.eigenvalue)
    assert sizes[-1] < 1e-3  # still small: the linear regime


def test_discrete_model_predicts_the_plant_fmus_step_for_a_small_force(home, fmu_dir: Path) -> None:
    df = np.array([0.01, -0.02, 0.015, 0.0, 0.005, -0.01])
    host = FmuHost(fmu_dir / "StewartPlatform.fmu", "small_force")
    try:
        host.initialize()
        host.set(**dict(zip(FORCE_NAMES, home.u0 + df, strict=True)))
        host.slave.doStep(0.0, 0.01)
        after = np.array(host.get(*STATE))
    finally:
        host.close()
    predicted = home.x0 + home.a_discrete @ np.zeros(12) + home.b_discrete @ df
    assert np.abs(after - predicted).max() < 1e-3 * np.abs(predicted - home.x0).max()


def test_friction_off_changes_the_damping_and_the_files_hold_the_model(tmp_path: Path, capsys) -> None:
    frictionless = linearise(StewartPlatformModel(dataclasses.replace(PlatformParameters(), friction=False)))
    # Without friction the tipping modes are a pair +-sigma (no damping to split them).
    reals = sorted(m.eigenvalue.real for m in frictionless.modes())
    assert reals[-1] == pytest.approx(-reals[0], rel=1e-6)
    assert main(["linearise", "--friction", "off", "--out", str(tmp_path)]) == 0
    saved = np.load(tmp_path / "linear_model.npz")
    assert np.allclose(saved["A"], frictionless.a) and list(saved["states"]) == list(STATE)
    assert np.allclose(loadmat(tmp_path / "linear_model.mat")["Bd"], frictionless.b_discrete)
    assert (tmp_path / "bode.png").stat().st_size > 20_000
    assert "controllability rank 12 of 12" in capsys.readouterr().out
    control = pytest.importorskip("control")
    system = frictionless.to_control()
    assert isinstance(system, control.StateSpace) and system.nstates == 12
