"""settings/: the validation vocabulary accepts exactly what it documents, raises the caller's class with a message
naming the key, the value and the valid range; from_dict/to_dict; settings/ needs only the standard library, and
the package boundaries it was built to keep (human_model without controller/sim/experiments, controller without
sim/experiments/mujoco) still hold."""

from __future__ import annotations

import ast
import math
import subprocess
import sys
from dataclasses import dataclass, field
from fractions import Fraction
from pathlib import Path
from typing import Any, Literal

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

import settings
from settings import Checks

REPO = Path(__file__).resolve().parents[1]


class Boom(Exception):
    """The caller's own exception class: every check must raise exactly this."""


# Anything a setting might be given: numbers of every kind (NaN, inf, huge ints, bools, fractions, numpy scalars),
# strings, None and containers.
numbers_ = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(),
    st.integers(-(2**1100), 2**1100),  # beyond float range
    st.booleans(),
    st.fractions(),
    st.floats(allow_nan=True, allow_infinity=True).map(np.float64),
    st.integers(-1000, 1000).map(np.int64),
)
anything = st.one_of(numbers_, st.text(max_size=4), st.none(), st.lists(st.floats(), max_size=3), st.just({"a": 1}))
finite_floats = st.floats(-1e6, 1e6, allow_nan=False, allow_infinity=False)


def as_real(value: Any) -> float | None:
    """The oracle: a real number that is not a bool, as a float (None otherwise or beyond float range)."""
    if isinstance(value, bool | np.bool_) or not isinstance(value, int | float | Fraction | np.floating | np.integer):
        return None
    try:
        return float(value)
    except OverflowError:
        return None


def outcome(check: Any, *args: Any, **kwargs: Any) -> tuple[bool, Any]:
    """(accepted, returned value or the message); anything raised but Boom fails the test."""
    try:
        return True, check(*args, **kwargs, error=Boom)
    except Boom as exc:
        assert type(exc) is Boom
        return False, str(exc)


def rejected_naming(message: Any, name: str, value: Any, valid: str) -> None:
    assert message.startswith(f"{name}={value!r} "), message
    assert valid in message, (valid, message)


# --- numbers --------------------------------------------------------------------------------------


@given(value=anything)
def test_finite_accepts_exactly_the_finite_real_numbers(value: Any) -> None:
    x = as_real(value)
    ok, out = outcome(settings.finite, "gain", value, "N")
    assert ok == (x is not None and math.isfinite(x))
    if ok:
        assert out == x and type(out) is float
    else:
        rejected_naming(out, "gain", value, "must be a finite number [N]")


@given(value=anything, allow_inf=st.booleans())
def test_positive_accepts_exactly_the_numbers_above_zero(value: Any, allow_inf: bool) -> None:
    x = as_real(value)
    ok, out = outcome(settings.positive, "step_m", value, "m", allow_inf=allow_inf)
    assert ok == (x is not None and x > 0 and (math.isfinite(x) or allow_inf))
    if ok:
        assert out == x
    else:
        valid = "must be in (0, inf] m" if allow_inf else "must be a finite number > 0 [m]"
        rejected_naming(out, "step_m", value, valid)


@given(value=anything)
def test_non_negative_accepts_zero_but_not_below(value: Any) -> None:
    x = as_real(value)
    ok, out = outcome(settings.non_negative, "start_s", value, "s")
    assert ok == (x is not None and math.isfinite(x) and x >= 0)
    if not ok:
        rejected_naming(out, "start_s", value, "must be a finite number >= 0 [s]")


@given(value=anything, lo=finite_floats, strict=st.booleans())
def test_at_least_accepts_exactly_the_numbers_from_its_bound(value: Any, lo: float, strict: bool) -> None:
    x = as_real(value)
    ok, out = outcome(settings.at_least, "margin", value, lo, strict=strict)
    assert ok == (x is not None and math.isfinite(x) and (x > lo if strict else x >= lo))
    if not ok:
        rejected_naming(out, "margin", value, f"must be a finite number {'>' if strict else '>='} {lo}")


@given(value=st.one_of(anything, finite_floats), bounds=st.tuples(finite_floats, finite_floats).map(sorted),
       lo_open=st.booleans(), hi_open=st.booleans())
def test_in_range_accepts_exactly_its_interval(value: Any, bounds: list[float], lo_open: bool, hi_open: bool) -> None:
    lo, hi = bounds
    x = as_real(value)
    ok, out = outcome(settings.in_range, "time_limit_s", value, lo, hi, "s", lo_open=lo_open, hi_open=hi_open)
    inside = x is not None and (lo < x if lo_open else lo <= x) and (x < hi if hi_open else x <= hi)
    assert ok == inside
    if ok:
        assert out == x
    else:
        interval = f"{'(' if lo_open else '['}{lo}, {hi}{')' if hi_open else ']'} s"
        rejected_naming(out, "time_limit_s", value, f"must be in {interval}")


def test_in_range_prints_the_bounds_as_given_and_large_powers_of_two_as_such() -> None:
    assert outcome(settings.in_range, "x", 7, 0, 5, "s")[1] == "x=7 must be in [0, 5] s"
    assert outcome(settings.in_range, "x", 7.0, 0.0, 5.0)[1] == "x=7.0 must be in [0.0, 5.0]"
    seed = outcome(settings.integer_in, "seed", -1, 0, 2**63, hi_open=True)[1]
    assert seed == "seed=-1 must be an integer in [0, 2**63)"
    assert outcome(settings.in_range, "x", -1, 0, 1, note="(a share)")[1] == "x=-1 must be in [0, 1] (a share)"


# --- integers, choices, order, flags -------------------------------------------------------------


@given(value=st.one_of(anything, st.integers(-5, 60)), lo=st.integers(-10, 10),
       span=st.one_of(st.none(), st.integers(0, 50)), hi_open=st.booleans())
def test_integer_in_accepts_exactly_the_ints_in_range_and_never_a_bool(value: Any, lo: int, span: int | None,
                                                                       hi_open: bool) -> None:
    hi = None if span is None else lo + span
    ok, out = outcome(settings.integer_in, "volunteers", value, lo, hi, hi_open=hi_open)
    is_int = isinstance(value, int) and not isinstance(value, bool)
    in_range = is_int and lo <= value and (hi is None or (value < hi if hi_open else value <= hi))
    assert ok == in_range
    if ok:
        assert out is value
    else:
        valid = f">= {lo}" if hi is None else f"in [{lo}, {hi}{')' if hi_open else ']'}"
        rejected_naming(out, "volunteers", value, f"must be an integer {valid}")


@given(value=st.one_of(anything, st.sampled_from(["goal", "min_curvature"])),
       choices=st.lists(st.text(min_size=1, max_size=6), min_size=1, max_size=4, unique=True).map(tuple))
def test_choice_accepts_exactly_the_listed_values_and_lists_them(value: Any, choices: tuple[str, ...]) -> None:
    ok, out = outcome(settings.choice, "axis", value, choices)
    assert ok == (value in choices)
    if ok:
        assert out is value
    else:
        rejected_naming(out, "axis", value, f"is not valid; choose one of {', '.join(map(repr, choices))}")


def test_choice_refuses_an_array_instead_of_failing_on_its_truth_value() -> None:
    assert not outcome(settings.choice, "axis", np.array(["goal", "x"]), ("goal",))[0]


@given(lo=st.one_of(numbers_, st.text(max_size=2)), hi=st.one_of(numbers_, st.text(max_size=2)), strict=st.booleans())
def test_less_and_greater_accept_exactly_ordered_pairs(lo: Any, hi: Any, strict: bool) -> None:
    try:
        ordered = bool(lo < hi if strict else lo <= hi)
    except (TypeError, OverflowError):
        ordered = False
    op = "<" if strict else "<="
    ok, out = outcome(settings.less, "d_min", lo, "d_max", hi, "N·s/m", strict=strict)
    assert ok == ordered
    if not ok:
        rejected_naming(out, "d_min", lo, f"must be {op} d_max={hi!r} [N·s/m]")
    ok, out = outcome(settings.greater, "peak_N", hi, "preferred_N", lo, strict=strict)
    assert ok == ordered
    if not ok:
        rejected_naming(out, "peak_N", hi, f"must be {'>' if strict else '>='} preferred_N={lo!r}")


@given(value=anything)
def test_flag_accepts_only_true_and_false(value: Any) -> None:
    ok, out = outcome(settings.flag, "planar", value)
    assert ok == isinstance(value, bool)
    if not ok:
        rejected_naming(out, "planar", value, "must be a bool")


# --- vectors --------------------------------------------------------------------------------------

containers = st.one_of(
    st.lists(numbers_, max_size=4),
    st.lists(numbers_, max_size=4).map(tuple),
    st.lists(finite_floats, min_size=3, max_size=3),
    st.lists(finite_floats, max_size=4).map(np.array),
    st.lists(finite_floats, min_size=6, max_size=6).map(lambda xs: np.array(xs).reshape(3, 2)),
    st.text(max_size=4),
    st.just(b"abc"),
    st.just(np.float64(1.0)),
    st.just(np.array(1.0)),  # 0-d: no length
    st.just({1.0: 2.0, 3.0: 4.0, 5.0: 6.0}),
    st.just({1.0, 2.0, 3.0}),
    numbers_,
    st.none(),
)


@given(value=containers, n=st.integers(1, 4))
def test_vector_accepts_exactly_n_finite_numbers_in_any_sized_sequence(value: Any, n: int) -> None:
    ok, out = outcome(settings.vector, "p_goal", value, n, "m")
    sequence = isinstance(value, list | tuple) or (isinstance(value, np.ndarray) and value.ndim == 1)
    xs = [as_real(x) for x in value] if sequence else []
    assert ok == (sequence and len(xs) == n and all(x is not None and math.isfinite(x) for x in xs))
    if ok:
        assert out == tuple(xs) and type(out) is tuple and all(type(x) is float for x in out)
    else:
        rejected_naming(out, "p_goal", value, f"must hold {n} finite numbers [m]")


# --- one class per package ------------------------------------------------------------------------


def test_checks_binds_every_function_to_the_callers_class() -> None:
    check = Checks(Boom)
    for function in settings.VOCABULARY:
        assert getattr(check, function.__name__).keywords == {"error": Boom}
    with pytest.raises(Boom, match=r"^rate_Hz=0 must be a finite number > 0$"):
        check.positive("rate_Hz", 0)
    assert check.positive("rate_Hz", 100) == 100.0
    with pytest.raises(AttributeError, match="no check 'posative'.*positive"):
        check.posative  # noqa: B018
    with pytest.raises(ValueError, match="x=nan must be a finite number"):  # the default class
        settings.finite("x", math.nan)


def test_every_package_raises_its_own_class() -> None:
    from controller.errors import ConfigError
    from controller.errors import check as controller_check
    from experiments.errors import ExperimentConfigError
    from experiments.errors import check as experiments_check
    from human_model.errors import HumanModelError
    from human_model.errors import check as human_check
    from sim.errors import SimConfigError
    from sim.errors import check as sim_check

    for check, error in ((controller_check, ConfigError), (sim_check, SimConfigError), (human_check, HumanModelError),
                         (experiments_check, ExperimentConfigError)):
        with pytest.raises(error) as info:
            check.integer_in("n", True, 0, 5)
        assert type(info.value) is error and str(info.value) == "n=True must be an integer in [0, 5]"


# --- from_dict / to_dict --------------------------------------------------------------------------


@dataclass(frozen=True)
class Inner:
    gain: float = 1.0
    mode: Literal["a", "b"] = "a"

    def __post_init__(self) -> None:
        settings.positive("gain", self.gain, error=Boom)


@dataclass(frozen=True)
class Outer:
    n: int = 2
    on: bool = True
    name: str = "x"
    point: tuple[float, float] = (0.0, 1.0)
    grid: tuple[int, ...] = (1, 2)
    inner: Inner = field(default_factory=Inner)


@given(gain=st.floats(0.1, 10.0), n=st.integers(-5, 5), grid=st.lists(st.integers(0, 9), max_size=3).map(tuple))
def test_from_dict_inverts_to_dict(gain: float, n: int, grid: tuple[int, ...]) -> None:
    cfg = Outer(n=n, grid=grid, inner=Inner(gain=gain, mode="b"))
    data = settings.to_dict(cfg)
    assert data["inner"] == {"gain": gain, "mode": "b"} and data["point"] == [0.0, 1.0]
    assert settings.from_dict(Outer, data, error=Boom) == cfg


@pytest.mark.parametrize(
    ("data", "message"),
    [
        ({"m": 1}, r"^Outer: unknown key\(s\) 'm'; valid keys: n, on, name, point, grid, inner$"),
        ({"inner": {"gian": 1.0}}, r"^inner: unknown key\(s\) 'gian'; valid keys: gain, mode$"),
        ({"inner": {"gain": -1.0}}, r"^inner: gain=-1.0 must be a finite number > 0$"),
        ({"inner": {"gain": True}}, r"^inner.gain=True must be a number$"),
        ({"inner": {"mode": "c"}}, r"^inner.mode='c' is not valid; choose one of 'a', 'b'$"),
        ({"inner": 3}, r"^inner: expected a table of settings, got 3$"),
        ({"n": 1.5}, r"^n=1.5 must be an integer$"),
        ({"on": 1}, r"^on=1 must be true or false$"),
        ({"name": 7}, r"^name=7 must be a string$"),
        ({"point": [0.0]}, r"^point=\[0.0\] must hold 2 items$"),
        ({"point": 0.0}, r"^point=0.0 must be a list$"),
        ({"grid": [1, "2"]}, r"^grid\[1\]='2' must be an integer$"),
    ],
)
def test_from_dict_refuses_bad_tables_naming_the_dotted_key(data: dict, message: str) -> None:
    with pytest.raises(Boom, match=message) as info:
        settings.from_dict(Outer, data, error=Boom)
    assert type(info.value) is Boom


def test_controller_config_keeps_its_from_dict_raising_config_error() -> None:
    from controller.config import from_dict, to_dict
    from controller.errors import ConfigError

    assert to_dict is settings.to_dict
    with pytest.raises(ConfigError, match=r"^inner\.gain='x' must be a number$"):
        from_dict(Outer, {"inner": {"gain": "x"}})


# --- dependencies ---------------------------------------------------------------------------------


def _imported_modules(package: str) -> set[str]:
    """Top-level names of every module imported anywhere (also inside functions) in a package's source."""
    names = set()
    for path in (REPO / package).rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Import):
                names.update(alias.name.split(".")[0] for alias in node.names)
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names.add(node.module.split(".")[0])
    return names


def test_settings_source_imports_only_the_standard_library() -> None:
    outside = _imported_modules("settings") - set(sys.stdlib_module_names) - {"settings", "__future__"}
    assert not outside, outside


def _new_modules_after(statement: str) -> list[str]:
    """The top-level names of the modules a fresh interpreter loads for `statement` (beyond its start-up)."""
    code = (f"import sys; before = set(sys.modules); {statement}; "
            "print(' '.join(sorted({m.split('.')[0] for m in set(sys.modules) - before})))")
    out = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    return out.stdout.split()


def test_importing_settings_loads_only_the_standard_library() -> None:
    outside = set(_new_modules_after("import settings")) - set(sys.stdlib_module_names) - {"settings"}
    assert not outside, outside


def _all_modules(package: str) -> str:
    modules = sorted(p.stem for p in (REPO / package).glob("*.py") if p.stem != "__init__")
    return "; ".join(f"import {package}.{module}" for module in modules)


def test_human_model_depends_on_no_other_package_of_the_project_but_settings() -> None:
    project = {"controller", "sim", "experiments", "mujoco"}
    assert not _imported_modules("human_model") & project
    assert not set(_new_modules_after(_all_modules("human_model"))) & project


def test_controller_depends_on_neither_sim_nor_experiments_nor_mujoco() -> None:
    banned = {"sim", "experiments", "mujoco", "human_model"}
    assert not _imported_modules("controller") & banned
    assert not set(_new_modules_after(_all_modules("controller"))) & banned
