"""Exception base for the experiments package."""


class ExperimentError(Exception):
    """Base class of every error raised by experiments/."""


class ExperimentConfigError(ExperimentError, ValueError):
    """A campaign setting, a command-line value or a configuration file is invalid."""


class ResumeError(ExperimentError):
    """An existing results folder cannot be resumed with the requested configuration."""


class ResultsFormatError(ExperimentError):
    """A results file exists but is not in the format this code writes."""
