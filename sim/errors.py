"""Exception base for the simulation package."""


class SimError(Exception):
    """Base class of every error raised by sim/."""


class SimConfigError(SimError, ValueError):
    """A simulation setting is invalid."""


class SimActionError(SimError, ValueError):
    """An environment action is not an element of its action space (wrong shape or type, not finite)."""
