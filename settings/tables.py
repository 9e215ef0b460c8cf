"""Frozen settings dataclasses to and from nested mappings (a parsed TOML file), strictly.

`from_dict(cls, data, error=...)` builds the dataclass `cls` from a nested mapping: missing keys take their
defaults; unknown keys (the valid ones listed), wrong types and the dataclasses' own checks raise `error`
(the caller's exception class), naming the key's dotted path (`vaf.tau_s`, `safety.box_min_m[1]`).
`to_dict` is its inverse: `from_dict(type(c), to_dict(c)) == c`. A field whose metadata names `derived_from`
(another setting it always equals, e.g. the axis QP's `planar` = `admittance.planar`) is neither read nor
written: a table that sets it is an error naming the setting it follows.

Field types understood: bool, int, float (an int is read as a float; a bool is not a number), str,
Literal[...], tuple[X, ...], tuple[X, Y, ...] and nested dataclasses.
"""

from __future__ import annotations

import dataclasses
import types
import typing
from collections.abc import Mapping
from typing import Any, Literal, TypeVar

T = TypeVar("T")


def from_dict(cls: type[T], data: Mapping[str, Any], where: str = "", *, error: type[Exception] = ValueError) -> T:
    """Build the dataclass `cls` from a nested mapping; missing keys take their defaults.

    Raises `error` for unknown keys (listing the valid ones), wrong types and invalid values, naming the
    key's dotted path (`where` is the path of `data` itself, "" at the top).
    """
    if not dataclasses.is_dataclass(cls):
        raise TypeError(f"{cls!r} is not a dataclass")
    label = where or cls.__name__
    if not isinstance(data, Mapping):
        raise error(f"{label}: expected a table of settings, got {data!r}")
    hints = typing.get_type_hints(cls)
    derived = {f.name: f.metadata["derived_from"] for f in dataclasses.fields(cls) if "derived_from" in f.metadata}
    names = [f.name for f in dataclasses.fields(cls) if f.init and f.name not in derived]
    for k in data:
        if k in derived:
            raise error(f"{label}: {k!r} is not a setting of its own here: it follows {derived[k]}")
    unknown = [k for k in data if k not in names]
    if unknown:
        raise error(f"{label}: unknown key(s) {', '.join(map(repr, unknown))}; valid keys: {', '.join(names)}")
    kwargs = {k: _convert(hints[k], v, f"{where}.{k}" if where else k, error) for k, v in data.items()}
    try:
        return cls(**kwargs)
    except error as exc:
        raise error(f"{where}: {exc}" if where else str(exc)) from None
    except (ValueError, TypeError) as exc:  # a section written by someone else may raise plain ValueError
        raise error(f"{label}: {exc}") from None


def _convert(tp: Any, value: Any, where: str, error: type[Exception]) -> Any:
    origin = typing.get_origin(tp)
    if dataclasses.is_dataclass(tp):
        return from_dict(tp, value, where, error=error)
    if tp is bool:
        if not isinstance(value, bool):
            raise error(f"{where}={value!r} must be true or false")
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise error(f"{where}={value!r} must be an integer")
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise error(f"{where}={value!r} must be a number")
        return float(value)
    if tp is str:
        if not isinstance(value, str):
            raise error(f"{where}={value!r} must be a string")
        return value
    if origin is Literal:
        choices = typing.get_args(tp)
        if value not in choices:
            raise error(f"{where}={value!r} is not valid; choose one of {', '.join(map(repr, choices))}")
        return value
    if origin is tuple:
        if not isinstance(value, list | tuple):
            raise error(f"{where}={value!r} must be a list")
        args = typing.get_args(tp)
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_convert(args[0], x, f"{where}[{i}]", error) for i, x in enumerate(value))
        if len(value) != len(args):
            raise error(f"{where}={value!r} must hold {len(args)} items")
        return tuple(_convert(a, x, f"{where}[{i}]", error) for i, (a, x) in enumerate(zip(args, value)))
    if origin in (typing.Union, types.UnionType):
        raise TypeError(f"{where}: optional/union settings are not supported (TOML has no null)")
    raise TypeError(f"{where}: unsupported setting type {tp!r}")


def to_dict(obj: Any) -> dict[str, Any]:
    """A dataclass as nested dicts of TOML-writable values (tuples become lists)."""
    if not dataclasses.is_dataclass(obj) or isinstance(obj, type):
        raise TypeError(f"{obj!r} is not a dataclass instance")
    return {f.name: _plain(getattr(obj, f.name)) for f in dataclasses.fields(obj) if f.init and "derived_from" not in f.metadata}


def _plain(value: Any) -> Any:
    if dataclasses.is_dataclass(value):
        return to_dict(value)
    if isinstance(value, tuple | list):
        return [_plain(x) for x in value]
    return value
