"""The one exception base of the synthetic-operator package."""


class HumanModelError(Exception):
    """Bad operator parameters, task or inputs; the message names the value and the valid range."""
