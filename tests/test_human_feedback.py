"""Delay lines return the newest sample at least the delay old; the release check needs a dwell."""

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from human_model import HumanModelError
from human_model.feedback import REST_DWELL_S, DelayLine, ReleaseMonitor


@settings(max_examples=80, deadline=None)
@given(st.floats(0.0, 0.5), st.floats(0.001, 0.02), st.integers(1, 400))
def test_delayed_sample_is_never_younger_than_the_delay_nor_a_period_older(delay: float, period: float, n: int) -> None:
    line = DelayLine(delay)
    for k in range(n):
        t = k * period
        line.push(t, (t,))
        (t_sample,) = line.read(t)
        if t >= delay:
            assert t - delay - period - 1e-9 < t_sample <= t - delay + 1e-9
        else:
            assert t_sample == 0.0  # before the history is long enough: the first sample


def test_read_before_push_and_negative_delay_are_errors() -> None:
    with pytest.raises(HumanModelError, match="before any push"):
        DelayLine(0.1).read(0.0)
    with pytest.raises(HumanModelError, match="delay_s"):
        DelayLine(-0.01)


def test_release_needs_the_conditions_without_a_break_for_the_dwell() -> None:
    monitor, dt = ReleaseMonitor(), 0.004
    n_dwell = round(REST_DWELL_S / dt)
    assert not any(monitor.update(dt, True) for _ in range(n_dwell - 2))
    assert not monitor.update(dt, False)  # a break restarts the count
    results = [monitor.update(dt, True) for _ in range(n_dwell)]
    assert results[-1] and not any(results[:-2])
