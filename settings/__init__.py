"""One validation vocabulary for the settings of every package (standard library only: no numpy, and no
other package of this project, so that controller/ and human_model/ can both use it without depending on
each other).

- checks.py   finite, positive, non_negative, at_least, in_range, integer_in, choice, less, greater, vector,
              flag: each raises the caller's exception class with one message format; `Checks(error)` binds it
- tables.py   from_dict / to_dict: frozen dataclasses to and from nested mappings (TOML), unknown keys are errors
"""

from settings.checks import (
    VOCABULARY,
    Checks,
    at_least,
    choice,
    finite,
    flag,
    greater,
    in_range,
    integer_in,
    less,
    non_negative,
    positive,
    vector,
)
from settings.tables import from_dict, to_dict

__all__ = [
    "VOCABULARY",
    "Checks",
    "at_least",
    "choice",
    "finite",
    "flag",
    "from_dict",
    "greater",
    "in_range",
    "integer_in",
    "less",
    "non_negative",
    "positive",
    "to_dict",
    "vector",
]
