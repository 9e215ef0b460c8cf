"""Planner: minimum-jerk closed forms, the route around the column, the effort-limited pace."""

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from human_model.planner import (
    MIN_JERK_PEAK_SPEED,
    PACE_MIN,
    EffortPace,
    min_jerk_position,
    min_jerk_speed,
    min_jerk_speed_at_share,
    plan_route,
    route_step,
)


def test_min_jerk_closed_forms() -> None:
    assert min_jerk_position(0.0) == 0.0 and min_jerk_position(1.0) == 1.0 and min_jerk_position(0.5) == 0.5
    tau = np.linspace(0.0, 1.0, 20001)
    speed = np.array([min_jerk_speed(t) for t in tau])
    assert np.trapezoid(speed, tau) == pytest.approx(1.0, abs=1e-8)  # speed integrates to the whole way
    assert speed.max() == pytest.approx(MIN_JERK_PEAK_SPEED) and tau[speed.argmax()] == pytest.approx(0.5)
    pos = np.array([min_jerk_position(t) for t in tau])
    assert np.allclose(np.gradient(pos, tau), speed, atol=1e-6)
    assert min_jerk_speed(-0.1) == 0.0 and min_jerk_speed(1.1) == 0.0


@settings(max_examples=100, deadline=None)
@given(st.floats(1e-4, 1.0 - 1e-4))
def test_speed_at_share_inverts_the_position_profile(tau: float) -> None:
    share = min_jerk_position(tau)
    assert min_jerk_speed_at_share(share) == pytest.approx(min_jerk_speed(tau), abs=2e-5)


def test_straight_route_when_the_line_clears_the_circle() -> None:
    route = plan_route((0.5, -0.4), (0.5, 0.4), (0.0, 0.0), 0.3)
    assert route.side == 0 and route.length_m == pytest.approx(0.8)
    hx, hy, rem, side = route_step(0.5, -0.4, 0.5, 0.4, 0.0, 0.0, 0.3, 0)
    assert (hx, hy, rem, side) == pytest.approx((0.0, 1.0, 0.8, 0))


def test_route_around_the_column_matches_tangent_arc_tangent_closed_form() -> None:
    r, d = 0.33, math.hypot(0.1, 0.5)
    route = plan_route((0.1, -0.5), (0.1, 0.5), (0.0, 0.0), r)
    tangent = math.sqrt(d * d - r * r)
    arc = 2.0 * (math.atan2(0.5, 0.1) - math.acos(r / d))  # symmetric start and goal, via the +x side
    assert route.side == 1  # counter-clockwise: the shorter way, by the +x side
    assert route.length_m == pytest.approx(2.0 * tangent + r * arc)
    pts = route.points(0.002)
    assert np.linalg.norm(pts, axis=1).min() >= r - 1e-9
    assert pts[:, 0].min() >= 0.1 - 1e-9  # never on the far side
    assert np.sum(np.linalg.norm(np.diff(pts, axis=0), axis=1)) == pytest.approx(route.length_m, rel=1e-4)


@settings(max_examples=60, deadline=None)
@given(st.floats(-math.pi, math.pi), st.floats(-math.pi, math.pi), st.floats(0.35, 0.9), st.floats(0.35, 0.9),
       st.floats(0.1, 0.3))
def test_random_routes_stay_outside_the_circle_and_replanning_agrees(a0: float, a1: float, r0: float, r1: float,
                                                                       radius: float) -> None:
    start, goal = (r0 * math.cos(a0), r0 * math.sin(a0)), (r1 * math.cos(a1), r1 * math.sin(a1))
    assume(math.dist(start, goal) > 1e-3)
    route = plan_route(start, goal, (0.0, 0.0), radius)
    pts = route.points(0.002)
    assert np.linalg.norm(pts, axis=1).min() >= radius * (1 - 1e-6)
    assert route.length_m >= math.dist(start, goal) - 1e-12
    assert np.allclose(pts[0], start) and np.allclose(pts[-1], goal)
    # Walking the route with the per-period re-planning reaches the goal along the same length.
    x, y, walked, side = start[0], start[1], 0.0, route.side
    step = 0.002
    for _ in range(int(route.length_m / step) + 10):
        hx, hy, rem, side = route_step(x, y, goal[0], goal[1], 0.0, 0.0, radius, side)
        if rem <= step:
            walked += rem
            break
        x, y, walked = x + step * hx, y + step * hy, walked + step
        assert math.hypot(x, y) >= radius * (1 - 1e-3)
        assert side == route.side or route.side == 0
    assert walked == pytest.approx(route.length_m, rel=5e-3, abs=2e-3)


def test_effort_pace_holds_at_the_preferred_force_and_slows_exponentially_above_it() -> None:
    pace, dt = EffortPace(preferred_force_N=20.0, rate_per_s=2.0), 0.004
    for _ in range(500):
        kappa = pace.update(dt, 20.0)
    assert kappa == 1.0
    for _ in range(250):  # 1 s at twice the preferred force: the filter settles, then ln κ falls at rate 2
        kappa = pace.update(dt, 40.0)
    before = pace.log_pace
    for _ in range(100):
        pace.update(dt, 40.0)
    assert (pace.log_pace - before) / (100 * dt) == pytest.approx(-2.0, rel=1e-3)
    for _ in range(5000):
        kappa = pace.update(dt, 400.0)
    assert kappa == pytest.approx(PACE_MIN)
    for _ in range(5000):
        kappa = pace.update(dt, 0.0)  # no load: back to the full pace
    assert kappa == 1.0
