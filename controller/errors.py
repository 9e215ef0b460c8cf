"""Exception base for the controller package, and `check`: the validation vocabulary raising ConfigError."""

from settings import Checks


class ControllerError(Exception):
    """Base class of every error raised by the controller package."""


class ConfigError(ControllerError, ValueError):
    """A configuration value is invalid."""


check = Checks(ConfigError)  # check.positive(name, value), check.in_range(...), ... (settings/checks.py)


class SensorError(ControllerError, ValueError):
    """A sensor reading cannot be used where a valid one is required (e.g. for taring)."""


class StateError(ControllerError, RuntimeError):
    """A method was called in the wrong state (e.g. `step` before `reset`)."""
