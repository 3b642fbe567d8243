"""A test FMU for the master's Integer and Boolean connections (tests/test_typed_connections.py builds it)."""

from pythonfmu import Boolean, Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real


class Counter(Fmi2Slave):
    """Counts its steps (Integer, Boolean outputs) and echoes its Integer and Boolean inputs as Reals (a test FMU)."""

    author = "stewart-fmu tests"
    description = "Counts steps; echoes an Integer and a Boolean input"

    def __init__(self, **kwargs) -> None:  # noqa: ANN003 - PythonFMU's signature
        super().__init__(**kwargs)
        self.count, self.even, self.n_in, self.flag_in, self.n_seen, self.flag_seen = 0, True, 0, False, 0.0, 0.0
        self.register_variable(Integer("count", causality=Fmi2Causality.output, variability=Fmi2Variability.discrete))
        self.register_variable(Boolean("even", causality=Fmi2Causality.output, variability=Fmi2Variability.discrete))
        self.register_variable(Integer("n_in", causality=Fmi2Causality.input, variability=Fmi2Variability.discrete))
        self.register_variable(Boolean("flag_in", causality=Fmi2Causality.input, variability=Fmi2Variability.discrete))
        self.register_variable(Real("n_seen", causality=Fmi2Causality.output))
        self.register_variable(Real("flag_seen", causality=Fmi2Causality.output))

    def do_step(self, current_time: float, step_size: float) -> bool:  # noqa: ARG002 - PythonFMU's signature
        """Count the step; read the inputs."""
        self.count += 1
        self.even = self.count % 2 == 0
        self.n_seen, self.flag_seen = float(self.n_in), float(self.flag_in)
        return True
