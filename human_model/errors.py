"""The one exception base of the synthetic-operator package, and `check`: the validation vocabulary raising it."""

from settings import Checks


class HumanModelError(Exception):
    """Bad operator parameters, task or inputs; the message names the value and the valid range."""


check = Checks(HumanModelError)  # check.in_range(name, value, lo, hi, unit), ... (settings/checks.py)
