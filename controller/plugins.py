"""Plug-ins named in a configuration: `"package.module:function"` or `"path/to/file.py:function"`.

A configuration holds strings, not objects, so that it can be written to TOML, reloaded and sent to worker
processes. A reference names an importable module (on sys.path) or a Python file, and a callable in it:

    admittance.law = "my_laws:soft_when_fast"          # my_laws.py on sys.path (e.g. PYTHONPATH=.)
    admittance.law = "./laws/soft.py:soft_when_fast"   # a file, relative to the working directory

`check_reference` validates the syntax when a configuration is loaded; `load` imports the module once and
returns the callable, with an error naming the reference and what is wrong (no such module or file, no such
attribute, not callable). A file reference is resolved to an absolute path by `absolute` (the configuration
keeps that), so that worker processes started elsewhere find it.
"""

from __future__ import annotations

import functools
import hashlib
import importlib
import importlib.util
import re
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

from controller.errors import ConfigError

_MODULE = re.compile(r"^[A-Za-z_]\w*(\.[A-Za-z_]\w*)*$")
_ATTR = re.compile(r"^[A-Za-z_]\w*(\.[A-Za-z_]\w*)*$")
FORMAT = "'package.module:function' or 'path/to/file.py:function'"


def is_reference(value: object) -> bool:
    """A string with a ':' (a plug-in reference rather than a built-in name)."""
    return isinstance(value, str) and ":" in value


def check_reference(name: str, value: object) -> None:
    """ConfigError naming `name` unless `value` is a well-formed reference (it is not imported here)."""
    if not isinstance(value, str) or value.count(":") < 1:
        raise ConfigError(f"{name}={value!r} must be a plug-in reference {FORMAT}")
    where, _, attr = value.rpartition(":")
    if not _ATTR.match(attr) or not (where.endswith(".py") or _MODULE.match(where)):
        raise ConfigError(f"{name}={value!r} must be a plug-in reference {FORMAT}")


def checked(name: str, value: object, error: type[Exception] = ConfigError) -> str:
    """`value` checked (`check_reference`, raising `error` with the same message) and made `absolute`: what a
    configuration keeps."""
    try:
        check_reference(name, value)
    except ConfigError as exc:
        if error is ConfigError:
            raise
        raise error(str(exc)) from None
    return absolute(value)  # type: ignore[arg-type]


def absolute(value: str) -> str:
    """A file reference with its path made absolute (module references unchanged)."""
    where, _, attr = value.rpartition(":")
    if where.endswith(".py"):
        return f"{Path(where).expanduser().resolve()}:{attr}"
    return value


def load(name: str, value: str) -> Callable[..., Any]:
    """The callable `value` names; ConfigError naming `name` and the reference if it cannot be loaded."""
    check_reference(name, value)
    return _load(absolute(value), name)


def build(name: str, value: str, *args: Any) -> Any:
    """Call the plug-in `value` names with `args`; ConfigError naming `name` if it cannot be loaded or raises."""
    factory = load(name, value)
    try:
        return factory(*args)
    except Exception as exc:  # noqa: BLE001 - the plug-in's own error, reported with its reference
        raise ConfigError(f"{name}={value!r}: calling it raised {type(exc).__name__}: {exc}") from None


@functools.lru_cache(maxsize=64)
def _load(value: str, name: str) -> Callable[..., Any]:
    where, _, attr = value.rpartition(":")
    try:
        module = _module_from_file(where) if where.endswith(".py") else importlib.import_module(where)
    except ConfigError:
        raise
    except Exception as exc:  # noqa: BLE001 - any import failure is the plug-in's, reported with its name
        raise ConfigError(f"{name}={value!r}: cannot import {where!r}: {type(exc).__name__}: {exc}") from None
    obj: Any = module
    for part in attr.split("."):
        if not hasattr(obj, part):
            raise ConfigError(f"{name}={value!r}: {where!r} has no attribute {attr!r}")
        obj = getattr(obj, part)
    if not callable(obj):
        raise ConfigError(f"{name}={value!r}: {attr!r} is a {type(obj).__name__}, not a callable")
    return obj


def _module_from_file(path_text: str) -> Any:
    path = Path(path_text)
    if not path.is_file():
        raise ConfigError(f"plug-in file {path_text!r} does not exist")
    module_name = "_vaf_plugin_" + hashlib.sha1(str(path).encode()).hexdigest()[:12]  # the same in every process
    if module_name in sys.modules:
        return sys.modules[module_name]
    spec = importlib.util.spec_from_file_location(module_name, path)
    if spec is None or spec.loader is None:
        raise ConfigError(f"plug-in file {path_text!r} cannot be loaded as a Python module")
    module = importlib.util.module_from_spec(spec)
    sys.modules[module_name] = module  # before exec: dataclasses and pickling look the module up
    try:
        spec.loader.exec_module(module)
    except BaseException:
        del sys.modules[module_name]
        raise
    return module
