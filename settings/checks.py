"""The validation vocabulary: one small function per kind of check, each raising the caller's exception class.

Every function takes the key's name and its value, raises `error` (the caller's own class, e.g.
`error=SimConfigError`; ValueError if none is given) when the value is not valid, and returns the value
checked (numbers as a float, `vector` as a tuple of floats), so a caller may store the normalised value.
One message format names the key, the bad value and what would be valid:

    {name}={value!r} must {what is valid}[ {unit}][ {note}]

    step_m=-0.03 must be a finite number > 0 [m]           positive("step_m", -0.03, "m")
    time_limit_s=0.0 must be in (0, 600] s                 in_range("time_limit_s", 0.0, 0, 600, "s", lo_open=True)
    volunteers=0 must be an integer in [1, 1000]           integer_in("volunteers", 0, 1, 1000)
    p_goal=(0.1, nan) must hold 2 finite numbers [m]       vector("p_goal", (0.1, nan), 2, "m")
    axis='x' is not valid; choose one of 'goal', 'path'    choice("axis", "x", ("goal", "path"))
    d_min=400.0 must be < d_max=400.0                      less("d_min", 400.0, "d_max", 400.0)

The unit follows an interval as a word (`[0, 5] s`) and a bound or a count in brackets (`>= 0 [s]`), so that it
is not read as part of the number; `note` appends why the range is what it is. Bounds print as given (pass 0 or
0.0 as the message should read), a power of two from 2**32 on as `2**k`.

A number is a real number that is not a bool (int, float, Fraction, numpy's scalars; not a string, None or an
array). NaN never passes; inf passes only where a function says so. An integer is a Python int that is not a bool
(numpy's integers are not accepted: settings come from TOML or Python code).

`Checks(error)` is the whole vocabulary with `error` bound; each package keeps one beside its exceptions
(`controller.errors.check`, `sim.errors.check`, ...), so a check reads `check.positive("rate_Hz", value)`.
"""

from __future__ import annotations

import functools
import math
import numbers
from collections.abc import Collection, Mapping, Set
from typing import Any, NoReturn, TypeVar

Error = type[Exception]
T = TypeVar("T")


def _fail(error: Error, name: str, value: Any, requirement: str, note: str) -> NoReturn:
    raise error(f"{name}={value!r} {requirement}{' ' + note if note else ''}")


def _bound(bound: Any) -> str:
    if isinstance(bound, int) and not isinstance(bound, bool) and bound >= 2**32 and bound & (bound - 1) == 0:
        return f"2**{bound.bit_length() - 1}"
    return str(bound)


def _bracketed(unit: str) -> str:
    return f" [{unit}]" if unit else ""


def _interval(lo: Any, hi: Any, unit: str, lo_open: bool, hi_open: bool) -> str:
    spaced_unit = f" {unit}" if unit else ""
    return f"in {'(' if lo_open else '['}{_bound(lo)}, {_bound(hi)}{')' if hi_open else ']'}{spaced_unit}"


def _real(value: Any) -> float | None:
    """The value as a float if it is a real number and not a bool, else None."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        return None
    try:
        return float(value)
    except (OverflowError, TypeError, ValueError):  # an int beyond float range
        return None


def finite(name: str, value: Any, unit: str = "", *, note: str = "", error: Error = ValueError) -> float:
    """A finite number."""
    x = _real(value)
    if x is None or not math.isfinite(x):
        _fail(error, name, value, f"must be a finite number{_bracketed(unit)}", note)
    return x


def at_least(name: str, value: Any, lo: float, unit: str = "", *, strict: bool = False, allow_inf: bool = False,
             note: str = "", error: Error = ValueError) -> float:
    """A number >= lo (> lo if strict), finite unless allow_inf (then +inf passes too)."""
    x = _real(value)
    if x is None or not (x > lo if strict else x >= lo) or not (math.isfinite(x) or allow_inf):
        if allow_inf:
            _fail(error, name, value, f"must be {_interval(lo, 'inf', unit, strict, False)}", note)
        bound = f"{'>' if strict else '>='} {_bound(lo)}"
        _fail(error, name, value, f"must be a finite number {bound}{_bracketed(unit)}", note)
    return x


def positive(
    name: str, value: Any, unit: str = "", *, allow_inf: bool = False, note: str = "", error: Error = ValueError
) -> float:
    """A number > 0, finite unless allow_inf (then +inf passes too: "in (0, inf]")."""
    return at_least(name, value, 0, unit, strict=True, allow_inf=allow_inf, note=note, error=error)


def non_negative(name: str, value: Any, unit: str = "", *, note: str = "", error: Error = ValueError) -> float:
    """A finite number >= 0."""
    return at_least(name, value, 0, unit, note=note, error=error)


def in_range(name: str, value: Any, lo: float, hi: float, unit: str = "", *, lo_open: bool = False,
             hi_open: bool = False, note: str = "", error: Error = ValueError) -> float:
    """A number in [lo, hi]; lo_open / hi_open leave a bound out. With finite bounds NaN and inf never pass."""
    x = _real(value)
    if x is None or not (lo < x if lo_open else lo <= x) or not (x < hi if hi_open else x <= hi):
        _fail(error, name, value, f"must be {_interval(lo, hi, unit, lo_open, hi_open)}", note)
    return x


def integer_in(name: str, value: Any, lo: int, hi: int | None = None, *, hi_open: bool = False, note: str = "",
               error: Error = ValueError) -> int:
    """A Python int (not a bool) in [lo, hi] ([lo, hi) if hi_open; hi None: no upper bound)."""
    ok = isinstance(value, int) and not isinstance(value, bool) and lo <= value
    if ok and hi is not None:
        ok = value < hi if hi_open else value <= hi
    if not ok:
        what = f">= {_bound(lo)}" if hi is None else _interval(lo, hi, "", False, hi_open)
        _fail(error, name, value, f"must be an integer {what}", note)
    return value


def choice(name: str, value: T, choices: tuple[Any, ...], *, note: str = "", error: Error = ValueError) -> T:
    """One of `choices` (compared with ==)."""
    try:
        ok = value in choices
    except (TypeError, ValueError):  # e.g. an array, whose == is elementwise
        ok = False
    if not ok:
        _fail(error, name, value, f"is not valid; choose one of {', '.join(map(repr, choices))}", note)
    return value


def _in_order(lo: Any, hi: Any, strict: bool, named: tuple[str, Any], other: tuple[str, Any], op: str, unit: str,
              note: str, error: Error) -> None:
    """lo < hi (<= if not strict), else `error` naming `named` first: "{named}={value} must be {op} {other}={value}"."""
    try:
        ok = bool(lo < hi if strict else lo <= hi)  # False for NaN
    except (TypeError, ValueError, OverflowError):  # a string against a number, an array, an int beyond numpy's
        ok = False
    if not ok:
        relation = f"{op}{'' if strict else '='} {other[0]}={other[1]!r}"
        _fail(error, named[0], named[1], f"must be {relation}{_bracketed(unit)}", note)


def less(name_lo: str, lo: Any, name_hi: str, hi: Any, unit: str = "", *, strict: bool = True, note: str = "",
         error: Error = ValueError) -> None:
    """Two settings in order: lo < hi (lo <= hi if not strict); the message names lo first."""
    _in_order(lo, hi, strict, (name_lo, lo), (name_hi, hi), "<", unit, note, error)


def greater(name_hi: str, hi: Any, name_lo: str, lo: Any, unit: str = "", *, strict: bool = True, note: str = "",
            error: Error = ValueError) -> None:
    """Two settings in order: hi > lo (hi >= lo if not strict); the message names hi first."""
    _in_order(lo, hi, strict, (name_hi, hi), (name_lo, lo), ">", unit, note, error)


def vector(name: str, value: Any, n: int, unit: str = "", *, note: str = "",
           error: Error = ValueError) -> tuple[float, ...]:
    """n finite numbers in any sized collection (tuple, list, 1-d numpy array; not a string, mapping or set)."""
    xs: tuple[float | None, ...] = ()
    if isinstance(value, Collection) and not isinstance(value, str | bytes | bytearray | Mapping | Set):
        try:
            xs = tuple(_real(x) for x in value)
        except TypeError:  # a 0-d array
            xs = ()
    if len(xs) != n or not all(x is not None and math.isfinite(x) for x in xs):
        _fail(error, name, value, f"must hold {n} finite numbers{_bracketed(unit)}", note)
    return xs  # type: ignore[return-value]


def flag(name: str, value: Any, *, note: str = "", error: Error = ValueError) -> bool:
    """True or False (not 0 / 1)."""
    if not isinstance(value, bool):
        _fail(error, name, value, "must be a bool", note)
    return value


VOCABULARY = (finite, at_least, positive, non_negative, in_range, integer_in, choice, less, greater, vector, flag)


class Checks:
    """The vocabulary with one exception class bound: `check = Checks(SimConfigError)`, then
    `check.positive("rate_Hz", value)` raises SimConfigError. The functions keep their signatures otherwise."""

    def __init__(self, error: Error) -> None:
        self.error = error
        for function in VOCABULARY:
            setattr(self, function.__name__, functools.partial(function, error=error))

    def __getattr__(self, name: str) -> Any:  # only reached for names the vocabulary does not have
        raise AttributeError(f"the validation vocabulary has no check {name!r}; it has: "
                             f"{', '.join(f.__name__ for f in VOCABULARY)}")

    def __repr__(self) -> str:
        return f"Checks({self.error.__name__})"
