"""Exception base for the simulation package."""


class SimError(Exception):
    """Base class of every error raised by sim/."""


class SimConfigError(SimError, ValueError):
    """A simulation setting is invalid."""
