"""The names the project's FMUs, scenarios and results share: variables, units, components.

A leaf: it imports nothing, so that any module can use these names without pulling in the
model or the FMUs.
"""

POSE_NAMES = ("x", "y", "z", "roll", "pitch", "yaw")
"""The platform's pose ``q`` in the base frame: position (m) and Z-Y-X Euler angles (rad)."""
RATE_NAMES = ("vx", "vy", "vz", "droll", "dpitch", "dyaw")
"""The pose's time derivatives ``q'``."""
POSE_UNITS = ("m", "m", "m", "rad", "rad", "rad")
RATE_UNITS = ("m/s", "m/s", "m/s", "rad/s", "rad/s", "rad/s")
STATE_NAMES = POSE_NAMES + RATE_NAMES
"""The plant's state ``x = [q; q']``."""
FORCE_NAMES = tuple(f"F{i}" for i in range(1, 7))
"""The six leg (actuator) forces (N)."""
LEG_NAMES = tuple(f"L{i}" for i in range(1, 7))
"""The six leg lengths (m)."""
LEG_RATE_NAMES = tuple(f"dL{i}" for i in range(1, 7))
"""Their rates of extension (m/s)."""
PLANT_OUTPUT_NAMES = STATE_NAMES + LEG_NAMES + LEG_RATE_NAMES
"""The plant FMU's outputs, in order (also the Sensors FMU's channels)."""
WRENCH_NAMES = ("Fx_ext", "Fy_ext", "Fz_ext", "Mx_ext", "My_ext", "Mz_ext")
"""An external wrench on the platform centre, in {B}: force (N) and moment (N m)."""
WRENCH_UNITS = ("N", "N", "N", "N.m", "N.m", "N.m")
REFERENCE_POSE_NAMES = tuple(f"{name}_ref" for name in POSE_NAMES)
"""The Trajectory FMU's outputs: the reference pose ..."""
REFERENCE_RATE_NAMES = tuple(f"{name}_ref" for name in RATE_NAMES)
"""... and its rate."""
DISTURBANCE_NAMES = tuple(f"Fd{i}" for i in range(1, 7))
"""The NMPC FMU's estimate of the leg-force disturbance (N) ..."""
DISTURBANCE_RATE_NAMES = tuple(f"dFd{i}" for i in range(1, 7))
"""... and of its rate (N/s)."""
ESTIMATE_NAMES = tuple(f"{name}_est" for name in STATE_NAMES)
"""The NMPC FMU's estimate of the state at its last measurement's instant."""
MEASURED_SUFFIX = "_measured"
"""What the Sensors FMU appends to a channel's name for its output."""

TRAJECTORY, CONTROLLER, PLATFORM = "trajectory", "controller", "platform"
"""Component names in the project's scenarios (results columns are ``<component>.<variable>``)."""
DISTURBANCE, SENSORS = "disturbance", "sensors"
"""The optional components: an external wrench on the plant, sensors between plant and controller."""

NATIVE_TWINS = ("StewartPlatform", "PID", "Trajectory", "Disturbance", "Sensors", "NMPC")
"""The PythonFMU FMUs that have a native twin (C, no Python): ``<name>Native.fmu`` and ``<name>Native3.fmu``."""
NATIVE_SUFFIX = "Native"
"""What a native twin's model identifier adds to its PythonFMU FMU's (FMI 2.0; FMI 3.0 adds ``Native3``)."""
