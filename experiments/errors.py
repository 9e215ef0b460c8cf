"""Exception base for the experiments package, and `check`: the validation vocabulary raising ExperimentConfigError."""

from settings import Checks


class ExperimentError(Exception):
    """Base class of every error raised by experiments/."""


class ExperimentConfigError(ExperimentError, ValueError):
    """A campaign setting, a command-line value or a configuration file is invalid."""


check = Checks(ExperimentConfigError)  # check.positive(name, value), check.integer_in(...), ... (settings/checks.py)


class ResumeError(ExperimentError):
    """An existing results folder cannot be resumed with the requested configuration."""


class ResultsFormatError(ExperimentError):
    """A results file exists but is not in the format this code writes."""
