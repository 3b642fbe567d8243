"""The NMPC controller as compiled C (``nmpc_controller.c``): measured state and reference in, forces out.

The twin of :class:`~stewart_fmu.control.nmpc.Nmpc`'s :meth:`~Nmpc.step` and
:meth:`~Nmpc.prepare_next`, all in C (the real-time iteration, the estimator, the delay
search, the first step's iteration), compiled into the native real-time iteration's library
(:func:`~stewart_fmu.native.nmpc_rti.compile_rti`). This binding runs it from Python, so that it
can be checked against the Python controller in the same closed loops; the native NMPC FMU will
call the same C.
"""

from __future__ import annotations

import ctypes
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from stewart_fmu.control import anderson, kalman
from stewart_fmu.control.nmpc_problem import FORCE_CHANGES, NmpcProblem
from stewart_fmu.errors import ParameterError
from stewart_fmu.model.platform import HOME_POSE, MAX_ABS_PITCH_RAD
from stewart_fmu.native.c_arrays import DOUBLES, c_array, pointer
from stewart_fmu.native.nmpc_rti import MESSAGE_SIZE, CProblem, Declared


class _Numbers(ctypes.Structure):
    _fields_ = [
        *[
            (name, ctypes.c_int)
            for name in (
                "horizon",
                "relinearise",
                "offset_free",
                "bias_correction",
                "input_delay",
                "terminal_cost",
                "legs_only",
                "first_step_qps",
                "rates_from_lengths",
                "anderson_depth",
            )
        ],
        ("anderson_damping", ctypes.c_double),
        ("sample_time", ctypes.c_double),
        ("leg_min", ctypes.c_double),
        ("leg_max", ctypes.c_double),
        ("noise_leg", ctypes.c_double),
        ("noise_leg_rate", ctypes.c_double),
        ("home_height", ctypes.c_double),
        ("max_pitch", ctypes.c_double),
        *[
            (name, DOUBLES)
            for name in (
                "process",
                "initial_covariance",
                "state_noise",
                "state_weight",
                "force_weight",
                "change_low",
                "change_high",
            )
        ],
    ]


@dataclass(frozen=True)
class NativeStep:
    """What one step of the C controller gave: the forces (N), the status, the QPs and any message."""

    force: np.ndarray
    status: int
    iterations: int
    message: str


class NativeNmpc:
    """The C controller for one problem (settings and prediction model fixed for its life).

    Parameters
    ----------
    library : Path
        From :func:`~stewart_fmu.native.nmpc_rti.compile_rti`.
    problem : NmpcProblem
        Settings, declaration and the prediction model's parameters.

    Raises
    ------
    ValueError
        A declaration the C cannot take, or no memory for its horizon.

    """

    def __init__(self, library: Path, problem: NmpcProblem) -> None:
        lib = ctypes.CDLL(str(library))
        lib.nmpc_new.restype = ctypes.c_void_p
        lib.nmpc_new.argtypes = [ctypes.POINTER(CProblem), ctypes.POINTER(_Numbers), ctypes.c_char_p, ctypes.c_size_t]
        lib.nmpc_free.argtypes = [ctypes.c_void_p]
        integer = ctypes.POINTER(ctypes.c_int)
        lib.nmpc_step.argtypes = [ctypes.c_void_p, DOUBLES, DOUBLES, DOUBLES, integer, integer]
        lib.nmpc_step.argtypes += [ctypes.c_char_p, ctypes.c_size_t]
        lib.nmpc_step.restype = ctypes.c_int
        lib.nmpc_prepare_next.argtypes = [ctypes.c_void_p]
        lib.nmpc_prepare.argtypes = [ctypes.c_void_p, DOUBLES, DOUBLES, ctypes.c_char_p, ctypes.c_size_t]
        lib.nmpc_prepare.restype = ctypes.c_int
        lib.nmpc_state_from_legs.argtypes = [ctypes.c_void_p, *[DOUBLES] * 3, ctypes.c_char_p, ctypes.c_size_t]
        lib.nmpc_state_from_legs.restype = ctypes.c_int
        lib.nmpc_state_size.restype = ctypes.c_size_t
        lib.nmpc_state_size.argtypes = [ctypes.c_void_p]
        lib.nmpc_get_state.argtypes = [ctypes.c_void_p, ctypes.c_char_p, ctypes.c_size_t]
        lib.nmpc_set_state.argtypes = [ctypes.c_void_p, ctypes.c_char_p, ctypes.c_size_t, ctypes.c_char_p]
        lib.nmpc_set_state.argtypes += [ctypes.c_size_t]
        lib.nmpc_set_state.restype = ctypes.c_int
        self.library = lib
        declared = Declared(problem)
        s, params = problem.settings, problem.params
        change = problem.hard_range(FORCE_CHANGES)
        rows = kalman.measured_rows(s)
        numbers = _Numbers(
            s.horizon,
            s.relinearise,
            int(s.offset_free),
            int(s.bias_correction),
            s.input_delay,
            int(s.terminal_cost),
            int(s.legs_only),
            s.first_step_qps,
            int(rows != kalman.STATE),
            anderson.DEPTH,
            anderson.DAMPING,
            s.sample_time,
            params.L_min,
            params.L_max,
            s.noise_leg,
            s.noise_leg_rate,
            float(HOME_POSE[2]),
            MAX_ABS_PITCH_RAD,
            declared.held(kalman.process_noise(s)),
            declared.held(kalman.initial_covariance(s)),
            declared.held(kalman.measurement_noise(s, None)),
            declared.held(problem.state_weight),
            declared.held(problem.force_weight),
            declared.held(change[0]) if change is not None else DOUBLES(),
            declared.held(change[1]) if change is not None else DOUBLES(),
        )
        message = ctypes.create_string_buffer(MESSAGE_SIZE)
        self._controller = lib.nmpc_new(ctypes.byref(declared.problem), ctypes.byref(numbers), message, MESSAGE_SIZE)
        if not self._controller:
            raise ValueError(message.value.decode() or "the native NMPC could not be made")

    def __del__(self) -> None:
        controller, self._controller = getattr(self, "_controller", None), None
        if controller:
            self.library.nmpc_free(controller)

    @staticmethod
    def _inputs(state: object, pose_ref: object, rate_ref: object) -> tuple[np.ndarray, np.ndarray]:
        measured = c_array(np.ravel(state))
        reference = c_array(np.concatenate([np.ravel(pose_ref), np.ravel(rate_ref)]))
        if measured.size != 12 or reference.size != 12:
            raise ParameterError(f"the state has {measured.size} entries and the reference {reference.size}; 12 each")
        return measured, reference

    def prepare(self, state: object, pose_ref: object, rate_ref: object) -> None:
        """As :meth:`Nmpc.prepare`: the first step solved ahead (both step orders).

        Raises
        ------
        ParameterError
            Bad input (the C's message).

        """
        measured, reference = self._inputs(state, pose_ref, rate_ref)
        message = ctypes.create_string_buffer(MESSAGE_SIZE)
        if self.library.nmpc_prepare(
            self._controller,
            pointer(measured),
            pointer(reference),
            message,
            MESSAGE_SIZE,
        ):
            raise ParameterError(message.value.decode())

    def step(self, state: object, pose_ref: object, rate_ref: object) -> NativeStep:
        """As :meth:`Nmpc.step`: the forces for the next sample.

        Raises
        ------
        ParameterError
            Bad input (the C's message); the controller is unchanged.

        """
        measured, reference = self._inputs(state, pose_ref, rate_ref)
        force, status, iterations = np.zeros(6), ctypes.c_int(0), ctypes.c_int(0)
        message = ctypes.create_string_buffer(MESSAGE_SIZE)
        failed = self.library.nmpc_step(
            self._controller,
            pointer(measured),
            pointer(reference),
            pointer(force),
            ctypes.byref(status),
            ctypes.byref(iterations),
            message,
            MESSAGE_SIZE,
        )
        if failed:
            raise ParameterError(message.value.decode())
        return NativeStep(force, status.value, iterations.value, message.value.decode())

    def state_from_legs(self, lengths: object, rates: object) -> np.ndarray:
        """As :meth:`Nmpc.state_from_legs`: ``[q; q']`` from leg lengths (m) and rates (m/s).

        Raises
        ------
        ParameterError
            A measurement is not finite, or no pose has these leg lengths near the guess.

        """
        legs = [c_array(np.ravel(v)) for v in (lengths, rates)]
        if any(v.size != 6 for v in legs):
            raise ParameterError("six leg lengths and six leg rates are needed")
        state = np.zeros(12)
        message = ctypes.create_string_buffer(MESSAGE_SIZE)
        pointers = [pointer(v) for v in (*legs, state)]
        if self.library.nmpc_state_from_legs(self._controller, *pointers, message, MESSAGE_SIZE):
            raise ParameterError(message.value.decode())
        return state

    def snapshot(self) -> bytes:
        """The controller's whole state as bytes (as an FMU state is serialized)."""
        size = self.library.nmpc_state_size(self._controller)
        buffer = ctypes.create_string_buffer(size)
        self.library.nmpc_get_state(self._controller, buffer, size)
        return buffer.raw

    def restore(self, state: bytes) -> None:
        """Go back to a :meth:`snapshot`.

        Raises
        ------
        ParameterError
            The bytes are not a state of a controller of this horizon (unchanged then).

        """
        message = ctypes.create_string_buffer(MESSAGE_SIZE)
        if self.library.nmpc_set_state(self._controller, state, len(state), message, MESSAGE_SIZE):
            raise ParameterError(message.value.decode())

    def prepare_next(self) -> None:
        """As :meth:`Nmpc.prepare_next`."""
        self.library.nmpc_prepare_next(self._controller)
