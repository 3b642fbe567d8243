"""The platform's exact linear model about an operating point, from CasADi's derivatives.

Continuous: ``dx/dt = A dx + B dF``, ``dy = C dx + D dF`` with ``x = [q; q']`` and the plant
FMU's outputs ``y = [q; q'; L; L']``; discrete: ``dx_{k+1} = A_d dx_k + B_d dF_k`` over one
step of the plant (RK4 with its substeps, the forces held), both from the model's own
functions by automatic differentiation: no finite differences.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import numpy as np

from stewart_fmu.files import atomic_path
from stewart_fmu.model.plant import rk4_step_function
from stewart_fmu.model.platform import HOME_POSE, StewartPlatformModel
from stewart_fmu.names import FORCE_NAMES, LEG_NAMES, PLANT_OUTPUT_NAMES, POSE_NAMES, STATE_NAMES


@dataclass(frozen=True)
class Mode:
    """One eigenvalue of ``A`` with its damping, natural frequency and shape in pose coordinates."""

    eigenvalue: complex
    """1/s."""
    damping: float
    """Damping ratio ``-Re(lambda) / |lambda|`` (negative: growing)."""
    natural_frequency: float
    """``|lambda|`` (rad/s)."""
    shape: np.ndarray
    """The eigenvector's pose part (6, complex), scaled to unit length with its largest entry real."""

    @property
    def unstable(self) -> bool:
        """Whether the mode grows (``Re(lambda) > 0``)."""
        return self.eigenvalue.real > 0


@dataclass(frozen=True)
class LinearModel:
    """The linear model about ``(x0, u0)`` (SI units: m, rad, m/s, rad/s, N)."""

    a: np.ndarray
    b: np.ndarray
    c: np.ndarray
    d: np.ndarray
    a_discrete: np.ndarray
    b_discrete: np.ndarray
    step: float
    """The discrete model's step (s)."""
    x0: np.ndarray
    u0: np.ndarray
    y0: np.ndarray
    state_names: tuple[str, ...] = STATE_NAMES
    input_names: tuple[str, ...] = FORCE_NAMES
    output_names: tuple[str, ...] = PLANT_OUTPUT_NAMES

    def modes(self) -> list[Mode]:
        """The eigenvalues of ``A``, fastest growing first."""
        values, vectors = np.linalg.eig(self.a)
        modes = []
        for value, vector in zip(values, vectors.T, strict=True):
            shape = vector[:6]
            norm = np.linalg.norm(shape)
            if norm > 0:
                shape = shape / norm
                shape = shape * np.exp(-1j * np.angle(shape[np.argmax(np.abs(shape))]))
            magnitude = abs(value)
            damping = -value.real / magnitude if magnitude > 0 else 0.0
            modes.append(Mode(complex(value), float(damping), float(magnitude), shape))
        return sorted(modes, key=lambda m: -m.eigenvalue.real)

    def modes_table(self) -> list[dict[str, float]]:
        """The modes as rows (``modes.csv``): eigenvalue, damping, natural frequency, shape magnitudes."""
        return [
            {
                "real_1_per_s": m.eigenvalue.real,
                "imag_rad_per_s": m.eigenvalue.imag,
                "damping": m.damping,
                "natural_frequency_rad_per_s": m.natural_frequency,
                "natural_frequency_Hz": m.natural_frequency / (2 * np.pi),
                **{f"shape_{n}": float(abs(v)) for n, v in zip(POSE_NAMES, m.shape, strict=True)},
            }
            for m in self.modes()
        ]

    def _outputs(self, names: tuple[str, ...]) -> np.ndarray:
        return self.c[[self.output_names.index(n) for n in names]]

    def controllability_rank(self) -> int:
        """Rank of ``[B, AB, ..., A^11 B]`` (each block scaled to unit norm: the powers span decades)."""
        return _krylov_rank(self.a, self.b)

    def observability_rank(self, outputs: tuple[str, ...] = LEG_NAMES) -> int:
        """Rank of ``[C; CA; ...; C A^11]`` for the ``outputs`` measured (the leg lengths by default)."""
        return _krylov_rank(self.a.T, self._outputs(outputs).T)

    def frequency_response(self, omega: np.ndarray, outputs: tuple[str, ...] = POSE_NAMES) -> np.ndarray:
        """``C (j omega I - A)^-1 B + D`` for ``outputs``: (frequencies, outputs, inputs), complex."""
        c = self._outputs(outputs)
        d = self.d[[self.output_names.index(n) for n in outputs]]
        identity = np.eye(self.a.shape[0])
        return np.array([c @ np.linalg.solve(1j * w * identity - self.a, self.b) + d for w in np.atleast_1d(omega)])

    def to_control(self) -> object:
        """A ``control.StateSpace`` (python-control, where it is installed)."""
        try:
            import control
        except ImportError:
            raise ImportError("to_control needs python-control (pip install control)") from None
        return control.ss(
            self.a,
            self.b,
            self.c,
            self.d,
            states=list(self.state_names),
            inputs=list(self.input_names),
            outputs=list(self.output_names),
        )

    def arrays(self) -> dict[str, np.ndarray]:
        """Every matrix and the operating point, by name (what the files hold)."""
        return {
            "A": self.a,
            "B": self.b,
            "C": self.c,
            "D": self.d,
            "Ad": self.a_discrete,
            "Bd": self.b_discrete,
            "step": np.array(self.step),
            "x0": self.x0,
            "u0": self.u0,
            "y0": self.y0,
            "states": np.array(self.state_names),
            "inputs": np.array(self.input_names),
            "outputs": np.array(self.output_names),
        }

    def save(self, folder: Path) -> list[Path]:
        """Write ``linear_model.npz``, ``linear_model.mat`` (with SciPy), a CSV per matrix and ``modes.csv``."""
        folder.mkdir(parents=True, exist_ok=True)
        written = [folder / "linear_model.npz"]
        with atomic_path(written[0]) as temporary:
            np.savez(temporary, **self.arrays())
        try:
            from scipy.io import savemat
        except ImportError:
            pass
        else:
            with atomic_path(folder / "linear_model.mat") as temporary:
                savemat(temporary, {k: v for k, v in self.arrays().items()})
            written.append(folder / "linear_model.mat")
        rows = {
            "A": self.state_names,
            "B": self.state_names,
            "Ad": self.state_names,
            "Bd": self.state_names,
            "C": self.output_names,
            "D": self.output_names,
        }
        columns = {
            "A": self.state_names,
            "Ad": self.state_names,
            "C": self.state_names,
            "B": self.input_names,
            "Bd": self.input_names,
            "D": self.input_names,
        }
        for name, matrix in (
            ("A", self.a),
            ("B", self.b),
            ("C", self.c),
            ("D", self.d),
            ("Ad", self.a_discrete),
            ("Bd", self.b_discrete),
        ):
            path = folder / f"{name}.csv"
            with atomic_path(path) as temporary, open(temporary, "w", newline="") as file:
                writer = csv.writer(file)
                writer.writerow(["", *columns[name]])
                for label, row in zip(rows[name], matrix, strict=True):
                    writer.writerow([label, *(repr(float(v)) for v in row)])  # exact: the shortest repr
            written.append(path)
        modes = self.modes_table()
        with atomic_path(folder / "modes.csv") as temporary, open(temporary, "w", newline="") as file:
            writer = csv.DictWriter(file, fieldnames=list(modes[0]))
            writer.writeheader()
            writer.writerows({k: f"{v:.6g}" for k, v in row.items()} for row in modes)
        written.append(folder / "modes.csv")
        return written


def _krylov_rank(a: np.ndarray, b: np.ndarray) -> int:
    blocks, block = [], b
    for _ in range(a.shape[0]):
        blocks.append(block / max(np.linalg.norm(block), 1e-300))
        block = a @ block
    return int(np.linalg.matrix_rank(np.hstack(blocks), tol=1e-9))


def linearise(
    model: StewartPlatformModel,
    pose: object = HOME_POSE,
    rates: object = np.zeros(6),
    forces: object | None = None,
    step: float = 0.01,
) -> LinearModel:
    """The linear model of ``model`` at ``(pose, rates)`` with the leg forces ``forces`` (N).

    ``forces`` defaults to the static forces that hold ``pose`` (the equilibrium at rest).
    The discrete model is one plant step of ``step`` (s), as the plant FMU takes it.
    """
    q = model.check_pose(pose)
    model.leg_lengths(q)  # a pose no leg length reaches has no linear model: StrokeError names the leg
    qd = np.asarray(rates, dtype=float).reshape(6)
    u0 = model.static_forces(q) if forces is None else np.asarray(forces, dtype=float).reshape(6)
    functions, p = model.functions, model.p
    x = ca.MX.sym("x", 12)
    u = ca.MX.sym("F", 6)
    xdot = functions.ode(x, u, p)
    outputs = ca.vertcat(x, functions.leg_lengths(x[:6], p), functions.leg_rates(x[:6], x[6:], p))
    after = rk4_step_function(functions)(x, u, np.zeros(6), p, step)
    jacobians = ca.Function(
        "linearisation",
        [x, u],
        [
            ca.jacobian(xdot, x),
            ca.jacobian(xdot, u),
            ca.jacobian(outputs, x),
            ca.jacobian(outputs, u),
            ca.jacobian(after, x),
            ca.jacobian(after, u),
            outputs,
        ],
    )
    x0 = np.concatenate([q, qd])
    a, b, c, d, ad, bd, y0 = (np.asarray(m, dtype=float) for m in jacobians(x0, u0))
    return LinearModel(a, b, c, d, ad, bd, float(step), x0, u0, y0.ravel())
