"""Exception base for the simulation package, and `check`: the validation vocabulary raising SimConfigError."""

from settings import Checks


class SimError(Exception):
    """Base class of every error raised by sim/."""


class SimConfigError(SimError, ValueError):
    """A simulation setting is invalid."""


check = Checks(SimConfigError)  # check.positive(name, value), check.in_range(...), ... (settings/checks.py)


class SimActionError(SimError, ValueError):
    """An environment action is not an element of its action space (wrong shape or type, not finite)."""
