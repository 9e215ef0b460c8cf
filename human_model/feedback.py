"""Layer 3: delayed feedback. Perception delay lines and the 'at rest, close enough: let go' check.

Sight (handle position against the goal) and touch (the own force and the hand's motion) reach the
operator's decisions late: visual corrections ≈ 150–250 ms, haptic ones ≈ 100–150 ms
(Franklin & Wolpert 2011). A `DelayLine` returns the newest sample at least `delay_s` old, so a
response can never come earlier than its delay (it may come up to one period later).
"""

from __future__ import annotations

from collections import deque

from human_model.errors import HumanModelError

REST_SPEED_M_PER_S = 0.005  # slower than this counts as 'at rest' [m/s]
REST_DWELL_S = 0.3  # the release conditions must hold this long before the hand lets go [s]
_T_EPS_S = 1e-9  # sample times within this of the delayed time count as old enough [s]


class DelayLine:
    """Samples pushed with their time; `read(t)` gives the newest one taken at or before t - delay.

    Before anything that old exists, the oldest sample is returned: the operator is taken to have seen
    the first state for a while before the trial began.
    """

    def __init__(self, delay_s: float) -> None:
        if not delay_s >= 0.0:
            raise HumanModelError(f"delay_s={delay_s!r} must be >= 0 s")
        self.delay_s = delay_s
        self._oldest: tuple[float, tuple[float, ...]] | None = None  # (time, sample): the one `read` gives
        self._newer: deque[tuple[float, tuple[float, ...]]] = deque()  # the samples pushed after it, in order

    def push(self, t_s: float, sample: tuple[float, ...]) -> None:
        if self._oldest is None:
            self._oldest = (t_s, sample)
        else:
            self._newer.append((t_s, sample))

    def push_read(self, t_s: float, sample: tuple[float, ...]) -> tuple[float, ...]:
        """`push(t_s, sample)` then `read(t_s)`, in one call (the operator's sight, every period)."""
        if self._oldest is None:
            self._oldest = (t_s, sample)
        else:
            self._newer.append((t_s, sample))
        newer, t_old = self._newer, t_s - self.delay_s + _T_EPS_S
        while newer and newer[0][0] <= t_old:
            self._oldest = newer.popleft()
        return self._oldest[1]

    def read(self, t_s: float) -> tuple[float, ...]:
        if self._oldest is None:
            raise HumanModelError("DelayLine.read before any push")
        newer, t_old = self._newer, t_s - self.delay_s + _T_EPS_S
        while newer and newer[0][0] <= t_old:
            self._oldest = newer.popleft()
        return self._oldest[1]


class ReleaseMonitor:
    """True once the release conditions have held for `REST_DWELL_S` without a break."""

    def __init__(self) -> None:
        self.held_s = 0.0

    def update(self, dt_s: float, conditions_met: bool) -> bool:
        self.held_s = self.held_s + dt_s if conditions_met else 0.0
        return self.held_s >= REST_DWELL_S
