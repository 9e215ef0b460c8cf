"""Exception base for the controller package."""


class ControllerError(Exception):
    """Base class of every error raised by the controller package."""


class ConfigError(ControllerError, ValueError):
    """A configuration value is invalid."""


class SensorError(ControllerError, ValueError):
    """A sensor reading cannot be used where a valid one is required (e.g. for taring)."""


class StateError(ControllerError, RuntimeError):
    """A method was called in the wrong state (e.g. `step` before `reset`)."""
