"""The plant: the platform's state advanced over a step with the leg forces held.

Integrator: classical Runge-Kutta 4 with fixed substeps of at most 2.5 ms. The smoothed
Coulomb terms make the equations stiff at small speeds (eigenvalues near -100 1/s with the
default friction, from ``tanh(v / 0.01)``); 2.5 ms keeps ``|lambda h| ~ 0.25``, well inside
RK4's stability region, and ``tests/test_integrator.py`` measures the error against CVODES
at tolerance 1e-12. A fixed step keeps the cost per step constant, which real-time hosts need.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path

import casadi as ca
import numpy as np

from stewart_fmu.errors import IntegrationError, StrokeError, check_finite, check_step_size
from stewart_fmu.model.compiled import compile_function, load_compiled
from stewart_fmu.model.model import StewartModel
from stewart_fmu.model.platform import HOME_POSE, MAX_ABS_PITCH_RAD, ZERO_WRENCH, StewartPlatformModel
from stewart_fmu.names import FORCE_NAMES, WRENCH_NAMES

NOMINAL_STEP_S = 0.01
"""Communication step the integrator is tuned for (s); longer steps are split into these."""

SUBSTEPS = 4
"""RK4 substeps per nominal step (so at most 2.5 ms each)."""
STEP_FUNCTION = "rk4_step"
"""Name of the step function (:func:`rk4_step_function`), also in its compiled library."""


def rk4_step_function(functions: StewartModel, substeps: int = SUBSTEPS) -> ca.Function:
    """``(x, F, w, p, h) -> x(t + h)``: ``substeps`` RK4 steps with ``F`` and ``w`` held (a CasADi function).

    The dynamics are :attr:`StewartModel.prepared_loaded_ode` (leg forces and external wrench),
    with the geometry of the parameters computed once per step.

    Parameters
    ----------
    functions : StewartModel
        The model's functions.
    substeps : int
        Number of RK4 steps of ``h / substeps`` each.

    """
    ode = functions.prepared_loaded_ode
    x = ca.MX.sym("x", 12)
    force = ca.MX.sym("F", 6)
    wrench = ca.MX.sym("w", 6)
    p = ca.MX.sym("p", functions.n_params)
    h = ca.MX.sym("h")
    geometry = functions.geometry(p)
    dt = h / substeps
    state = x
    for _ in range(substeps):
        k1 = ode(state, force, wrench, p, geometry)
        k2 = ode(state + dt / 2 * k1, force, wrench, p, geometry)
        k3 = ode(state + dt / 2 * k2, force, wrench, p, geometry)
        k4 = ode(state + dt * k3, force, wrench, p, geometry)
        state = state + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return ca.Function(STEP_FUNCTION, [x, force, wrench, p, h], [state], ["x", "F", "w", "p", "h"], ["x_next"])


def compile_step(functions: StewartModel, cache_dir: Path) -> tuple[Path | None, str]:
    """Compile the plant's step (:func:`rk4_step_function`) into ``cache_dir``: the library, or None and why.

    What the plant FMU ships; :func:`load_step` loads it (see :func:`compile_function`).
    """
    return compile_function(rk4_step_function(functions), cache_dir)


def load_step(library: Path) -> ca.Function:
    """The compiled step from a library of :func:`compile_step` (RuntimeError if it cannot be loaded)."""
    return load_compiled(STEP_FUNCTION, library)


class Plant:
    """The Stewart platform as a sampled plant: state ``x = [q; q']``, forces held over a step.

    Parameters
    ----------
    model : StewartPlatformModel, optional
        Model and parameters (the defaults of docs/contract.md when omitted).
    q0, qd0 : array_like, optional
        Initial pose (m, rad) and rates (m/s, rad/s); home at rest by default.
    stroke_is_error : bool
        When true, a step that takes a leg out of the stroke raises :class:`StrokeError` and
        leaves the state as it was before the step; when false, ``warn`` is called instead.
    warn : callable, optional
        Receives warning messages (for example an FMU logger); ignored warnings otherwise.
    step_function : casadi.Function, optional
        A compiled equivalent of :func:`rk4_step_function` (see
        :mod:`stewart_fmu.model.compiled`); the uncompiled one is built when omitted.

    """

    def __init__(
        self,
        model: StewartPlatformModel | None = None,
        q0: object = HOME_POSE,
        qd0: object = np.zeros(6),
        stroke_is_error: bool = True,
        warn: Callable[[str], None] | None = None,
        step_function: ca.Function | None = None,
    ) -> None:
        self.model = model if model is not None else StewartPlatformModel()
        self.stroke_is_error = stroke_is_error
        self.warn = warn if warn is not None else (lambda message: None)
        if step_function is None:
            step_function = rk4_step_function(self.model.functions)
        self._step = step_function
        self.time = 0.0
        self.reset(q0, qd0)

    def reset(self, q0: object = HOME_POSE, qd0: object = np.zeros(6), time: float = 0.0) -> None:
        """Set the state; the initial legs must be inside the stroke."""
        # Named as the initial-state parameters (x0 .. dyaw0), which is what a host set.
        check_finite(("x0", "y0", "z0", "roll0", "pitch0", "yaw0"), np.asarray(q0, dtype=float).reshape(6))
        pose = self.model.check_pose(q0)
        rates = np.asarray(qd0, dtype=float).reshape(6)
        check_finite(("vx0", "vy0", "vz0", "droll0", "dpitch0", "dyaw0"), rates)
        lengths = self.model.leg_lengths(pose, check_stroke=False)
        self.model.check_stroke(lengths, " in the initial state")
        self.state = np.concatenate([pose, rates])
        self._leg_lengths = lengths
        self.time = float(time)

    def snapshot(self) -> dict:
        """The whole internal state as plain data (JSON-ready): state vector and time."""
        return {"state": self.state.tolist(), "time": self.time}

    def restore(self, snapshot: dict) -> None:
        """Go back to a :meth:`snapshot` (no stroke check: a warning-mode plant may be outside it)."""
        state = np.asarray(snapshot["state"], dtype=float).reshape(12)
        check_finite("state", state)
        self.state = state
        self._leg_lengths = self.model.leg_lengths(state[:6], check_stroke=False)
        self.time = float(snapshot["time"])

    @property
    def pose(self) -> np.ndarray:
        """Pose ``q`` (m, rad)."""
        return self.state[:6]

    @property
    def rates(self) -> np.ndarray:
        """Pose rates ``q'`` (m/s, rad/s)."""
        return self.state[6:]

    @property
    def leg_lengths(self) -> np.ndarray:
        """Leg lengths (m), kept from the stroke check of the last step (not evaluated twice)."""
        return self._leg_lengths

    @property
    def leg_rates(self) -> np.ndarray:
        """Leg extension rates (m/s)."""
        return self.model.leg_rates(self.pose, self.rates)

    def step(self, forces: object, dt: float, wrench: object = ZERO_WRENCH) -> np.ndarray:
        """Advance the state by ``dt`` (s) with the leg forces ``F`` (N) held; return the state.

        ``wrench`` is an external force (N) and moment (N m) on the platform centre, in {B},
        held over the step too.

        Raises
        ------
        ParameterError
            A force or the wrench is not finite, or ``dt`` is not a positive finite number.
        StrokeError
            A leg leaves the stroke (when ``stroke_is_error``); the state stays unchanged.
        IntegrationError
            The state became non-finite or reached the Euler-angle singularity.

        """
        force = np.asarray(forces, dtype=float).reshape(6)
        check_finite(FORCE_NAMES, force)
        load = check_finite(WRENCH_NAMES, wrench)
        dt = check_step_size(dt)
        pieces = max(1, math.ceil(dt / NOMINAL_STEP_S - 1e-9))
        h = dt / pieces
        state = self.state
        for _ in range(pieces):
            state = np.asarray(self._step(state, force, load, self.model.p, h)).reshape(12)
            if not np.all(np.isfinite(state)):
                break  # diverged: reported below, no use integrating on
        end = self.time + dt
        if not np.all(np.isfinite(state)) or abs(state[4]) > MAX_ABS_PITCH_RAD:
            raise IntegrationError(
                f"the plant state left the valid region at t = {end:.4f} s (pitch = {state[4]:.4g} rad, "
                f"finite = {bool(np.all(np.isfinite(state)))}); the forces [{', '.join(f'{f:.4g}' for f in force)}] N "
                "drove it away"
            )
        lengths = self.model.leg_lengths(state[:6], check_stroke=False)
        try:
            self.model.check_stroke(lengths, f" at t = {end:.4f} s")
        except StrokeError as error:
            if self.stroke_is_error:
                raise
            self.warn(str(error))
        self.state = state
        self._leg_lengths = lengths
        self.time = end
        return state
