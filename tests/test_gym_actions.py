"""Actions of vaf/ManualGuidance-v0: anything but 2 real, finite numbers is one typed error naming the action."""

from __future__ import annotations

import functools
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from human_model.task import Task
from sim.errors import SimActionError, SimError
from sim.gym_env import ManualGuidanceEnv, check_action

T = 0.004
SHORT_TASK = Task((0.10, -0.50, 0.45), (0.10, -0.40, 0.45), time_limit_s=20.0)


@functools.cache
def env() -> ManualGuidanceEnv:
    """One environment for every example (building one takes a while)."""
    return ManualGuidanceEnv(task=SHORT_TASK)


finite = st.floats(allow_nan=False, allow_infinity=False, width=64)
real = st.one_of(finite, st.integers(-(2**62), 2**62))
non_finite = st.sampled_from([math.nan, math.inf, -math.inf])
not_a_number = st.one_of(
    st.none(), st.text(max_size=5), st.booleans(), st.complex_numbers(allow_nan=False).filter(lambda z: z.imag != 0),
    st.dictionaries(st.text(max_size=3), finite, max_size=2), st.just(b"\x00\xff"),
)
bad_actions = st.one_of(
    not_a_number,  # not a list, tuple or array at all
    finite,  # a scalar
    st.lists(real, min_size=0, max_size=1) | st.lists(real, min_size=3, max_size=5),  # wrong length
    st.tuples(non_finite, real) | st.tuples(real, non_finite),  # NaN or inf
    st.tuples(not_a_number, real) | st.tuples(real, not_a_number),  # an item that is not a real number
    st.lists(st.lists(finite, min_size=1, max_size=2), min_size=2, max_size=2),  # nested: shape (2, n) or ragged
    st.tuples(real, real).map(lambda a: np.array([a], dtype=float)),  # shape (1, 2)
    st.tuples(finite, finite).map(lambda a: np.array(a, dtype=complex) + 1j),  # complex array
    st.tuples(st.booleans(), st.booleans()).map(np.array),  # bool array
)
good_actions = st.tuples(real, real).flatmap(
    lambda a: st.sampled_from([
        list(a), tuple(a), np.array(a, dtype=float), np.array(np.clip(a, -1e30, 1e30), dtype=np.float32),
    ])
)


def _assert_names_action_and_space(exc: SimActionError) -> None:
    text = str(exc)
    assert text.startswith("action=") and "\n" not in text
    assert "Box([-1, 1]^2), float" in text
    assert "m_xy_kg" not in text and "d_xy_Ns_per_m" not in text  # the action, not what it would have set


@settings(max_examples=300, deadline=None)
@given(bad_actions)
def test_every_bad_action_is_one_typed_error_naming_it(action):
    with pytest.raises(SimActionError) as info:
        env().parameters_of(action)
    _assert_names_action_and_space(info.value)
    assert isinstance(info.value, SimError) and isinstance(info.value, ValueError)


@settings(max_examples=300, deadline=None)
@given(good_actions)
def test_two_real_finite_numbers_are_accepted_and_clipped(action):
    a = check_action(action)
    assert a.shape == (2,) and a.dtype == np.float64
    expected = np.clip(np.asarray(action, dtype=float), -1.0, 1.0)
    assert np.array_equal(a, expected)
    m, d = env().parameters_of(action)
    assert (m, d) == env().parameters_of(expected)
    assert math.isfinite(m) and math.isfinite(d) and m > 0 and d > 0


@pytest.mark.parametrize(
    ("action", "shown", "reason"),
    [
        (None, "action=None", "is a NoneType"),
        ("0.5, 0.5", "action='0.5, 0.5'", "is a str"),
        ({"d": 0.1}, "action={'d': 0.1}", "is a dict"),
        ([0.5 + 0.1j, 0.0], "action=[(0.5+0.1j), 0.0]", "holds complex128 values"),  # not cut to the real part
        ([math.nan, 0.0], "action=[nan, 0.0]", "is not finite"),  # named as the action, not as m_xy_kg
        (np.array([0.0, -math.inf], dtype=np.float32), "action=array([ 0., -inf], dtype=float32)", "is not finite"),
        ([0.1, 0.2, 0.3], "action=[0.1, 0.2, 0.3]", "has shape (3,)"),
        (np.zeros((2, 1)), "action=array([[0.], [0.]])", "has shape (2, 1)"),
        ([True, False], "action=[True, False]", "holds a bool"),
        ([0.5, True], "action=[0.5, True]", "holds a bool"),  # numpy alone would read it as [0.5, 1.0]
        (np.array([True, False]), "action=array([ True, False])", "holds bool values"),
    ],
)
def test_the_message_names_the_action_and_what_is_wrong(action, shown, reason):
    with pytest.raises(SimActionError) as info:
        check_action(action)
    assert str(info.value).startswith(f"{shown} {reason}")
    _assert_names_action_and_space(info.value)


def test_a_refused_action_leaves_the_episode_where_it_was():
    e = env()
    e.reset(seed=0)
    for bad in (None, [math.nan, 0.0], [0.2 + 1j, 0.0], "up"):
        with pytest.raises(SimActionError):
            e.step(bad)
    _, _, _, _, info = e.step([1, -1])  # ints are real numbers
    assert info["t_s"] == pytest.approx(e.action_every * T)  # the refused steps ran no period
    assert (info["m_xy_kg"], info["d_xy_Ns_per_m"]) == pytest.approx(e.parameters_of(np.array([1.0, -1.0])))


def test_an_ignored_action_is_still_checked():
    e = ManualGuidanceEnv(task=SHORT_TASK, agent_sets_parameters=False)
    e.reset(seed=0)
    with pytest.raises(SimActionError, match=r"action=\[nan, 0.0\] is not finite"):
        e.step([math.nan, 0.0])
