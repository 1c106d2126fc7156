"""Exceptions a run can stop with (user input errors live in :mod:`slabsph.config`)."""


class SimulationError(RuntimeError):
    """The run cannot continue: a numerical failure or a configured limit was reached."""


class SmoothingLengthError(SimulationError):
    """The h-rho iteration did not converge for some particle."""
