"""Goal inference among several candidate goals (controller/goal_inference.py): the geodesic around the column,
the recursive belief and its commit rule, the configuration's checks, and the multi-goal law in the controller."""

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from controller.config import ControllerConfig
from controller.errors import ConfigError
from controller.goal_inference import GoalBelief, GoalInferenceConfig, geodesic

T = 0.004
ORIGIN = (0.0, 0.0)


def logit(p: float) -> float:
    return math.log(p / (1.0 - p))


def belief(goals_xy, column_radius_m=0.0, **kw) -> GoalBelief:
    cfg = GoalInferenceConfig(goals_world_m=tuple((float(x), float(y), 0.3) for x, y in goals_xy), **kw)
    return GoalBelief(cfg, T, ORIGIN, column_radius_m)


def towards(p, g, step_m):
    """p moved step_m toward g."""
    d = math.dist(p, g)
    return (p[0] + step_m * (g[0] - p[0]) / d, p[1] + step_m * (g[1] - p[1]) / d)


def drive(b: GoalBelief, p, g, v_m_s, n, force_N=5.0):
    """n periods moving at v toward g (force along the motion); (end position, states)."""
    states = []
    for _ in range(n):
        q = towards(p, g, v_m_s * T)
        f = (force_N * (q[0] - p[0]) / (v_m_s * T), force_N * (q[1] - p[1]) / (v_m_s * T))
        p = q
        states.append(b.update(p, f))
    return p, states


# --- geodesic ---------------------------------------------------------------------------------------------------

coord = st.floats(-2.0, 2.0, allow_nan=False)
radius = st.floats(0.05, 0.6)


@st.composite
def outside_points(draw, n=2, margin=1e-3):
    """(center, r, points): n points at least `margin` outside the disc (center, r)."""
    c = (draw(st.floats(-0.5, 0.5)), draw(st.floats(-0.5, 0.5)))
    r = draw(radius)
    pts = []
    for _ in range(n):
        a = draw(st.floats(-math.pi, math.pi))
        rho = draw(st.floats(r + margin, r + 2.0))
        pts.append((c[0] + rho * math.cos(a), c[1] + rho * math.sin(a)))
    return c, r, pts


@given(st.floats(-1.5, 1.5), st.floats(-1.5, 1.5), st.floats(0.01, 1.0), st.floats(0.01, 1.0), radius, coord, coord)
@settings(max_examples=200, deadline=None)
def test_geodesic_is_the_straight_segment_when_it_misses_the_disc(x1, x2, h1, h2, r, cx, cy):
    # both ends above the line y = cy + r: the segment never enters the disc
    p, g = (cx + x1, cy + r + h1), (cx + x2, cy + r + h2)
    assume(math.dist(p, g) > 1e-9)
    length, u = geodesic(p, g, (cx, cy), r)
    d = math.dist(p, g)
    assert length == pytest.approx(d, rel=1e-12)
    assert u == pytest.approx(((g[0] - p[0]) / d, (g[1] - p[1]) / d), abs=1e-12)
    assert geodesic(p, g, (cx, cy), 0.0)[0] == pytest.approx(d, rel=1e-12)  # no disc: always the segment


@pytest.mark.parametrize("a, r", [(1.0, 0.25), (0.5, 0.4), (2.0, 0.1), (0.3, 0.29)])
def test_geodesic_around_a_disc_has_the_closed_form_length_and_leaves_on_the_tangent(a, r):
    p, g = (-a, 0.0), (a, 0.0)
    tangent = math.sqrt(a * a - r * r)
    expected = 2.0 * tangent + r * (math.pi - 2.0 * math.acos(r / a))
    length, u = geodesic(p, g, ORIGIN, r)
    assert length == pytest.approx(expected, rel=1e-12)
    assert length > 2.0 * a  # longer than the blocked segment
    assert math.hypot(*u) == pytest.approx(1.0, abs=1e-12)
    # u points at the tangent point T = p + tangent u: on the rim, perpendicular to its radius
    t_pt = (p[0] + tangent * u[0], p[1] + tangent * u[1])
    assert math.hypot(*t_pt) == pytest.approx(r, rel=1e-9)
    assert t_pt[0] * u[0] + t_pt[1] * u[1] == pytest.approx(0.0, abs=1e-12)
    # against p's outward radial (-1, 0): -tangent/a; sideways r/a (either way round: a tie)
    assert u[0] * -1.0 + u[1] * 0.0 == pytest.approx(-tangent / a, rel=1e-12)
    assert abs(u[1]) == pytest.approx(r / a, rel=1e-12)
    back, w = geodesic(g, p, ORIGIN, r)  # the other way round: same length, mirrored start
    assert back == pytest.approx(length, rel=1e-12)
    assert w[0] == pytest.approx(-tangent / a, rel=1e-12) and abs(w[1]) == pytest.approx(r / a, rel=1e-12)
    # shifted with the centre: the same
    c = (0.7, -1.3)
    assert geodesic((p[0] + c[0], c[1]), (g[0] + c[0], c[1]), c, r)[0] == pytest.approx(expected, rel=1e-9)


def test_geodesic_from_inside_the_disc_leaves_radially_from_the_rim():
    r, a = 0.25, 1.0
    length, u = geodesic((-0.1, 0.0), (a, 0.0), ORIGIN, r)  # p inside: out radially to the rim point (-r, 0) first
    assert u == pytest.approx((-1.0, 0.0), abs=1e-12)
    assert length == pytest.approx((r - 0.1) + math.sqrt(a * a - r * r) + r * (math.pi - math.acos(r / a)), rel=1e-12)
    assert geodesic((1.0, 2.0), (1.0, 2.0), ORIGIN, r) == (0.0, (0.0, 0.0))


@given(angle=st.floats(-math.pi, math.pi), rho=st.floats(0.15, 0.2499), step=st.floats(1e-6, 1e-3),
       heading=st.floats(-math.pi, math.pi))
@settings(max_examples=200, deadline=None)
def test_geodesic_length_is_continuous_inside_the_disc(angle, rho, step, heading):
    """A grip inside the inflated disc but outside the 0.15 m safety cylinder (where the grip can be) moves a little:
    the length moves a little too (at most 1 + r/rho times the step: the radial projection onto the rim), never
    jumps (it did by up to r - rho when the inside point was taken for its rim point)."""
    r, g = 0.25, (0.1, -0.6)
    p = (rho * math.cos(angle), rho * math.sin(angle))
    q = (p[0] + step * math.cos(heading), p[1] + step * math.sin(heading))
    bound = step * (1.0 + r / max(min(math.hypot(*p), math.hypot(*q)), 1e-3)) + 1e-12
    assert abs(geodesic(p, g, ORIGIN, r)[0] - geodesic(q, g, ORIGIN, r)[0]) <= bound


@given(outside_points(n=3))
@settings(max_examples=300, deadline=None)
def test_geodesic_properties(sample):
    c, r, (p, g, q) = sample
    assume(min(math.dist(p, g), math.dist(p, q), math.dist(q, g)) > 1e-6)  # (tiny separations: see the xfail below)
    length, u = geodesic(p, g, c, r)
    d = math.dist(p, g)
    assert math.isfinite(length)
    assert length >= d * (1.0 - 1e-12)  # never shorter than the segment
    assert math.hypot(*u) == pytest.approx(1.0, abs=1e-12)
    assert geodesic(g, p, c, r)[0] == pytest.approx(length, rel=1e-11, abs=1e-12)  # symmetric
    # at most tangent + half the circumference + tangent (the shorter way round turns at most pi)
    rp, rg = math.dist(p, c), math.dist(g, c)
    assert length <= math.sqrt(rp * rp - r * r) + math.sqrt(rg * rg - r * r) + math.pi * r + 1e-9
    # a metric: the triangle inequality through any third point outside the disc
    assert length <= geodesic(p, q, c, r)[0] + geodesic(q, g, c, r)[0] + 1e-9
    # u starts a shortest path: a step s along it (within the first straight leg) shortens the rest by exactly s
    s = 0.5 * min(d, math.sqrt(rp * rp - r * r))
    p1 = (p[0] + s * u[0], p[1] + s * u[1])
    assert geodesic(p1, g, c, r)[0] == pytest.approx(length - s, abs=1e-9)


@pytest.mark.parametrize("gap", [5.252460219941881e-297, 1e-170, 1e-13])
def test_geodesic_between_points_a_hair_apart_does_not_fail(gap):
    # length * length underflows to 0 below ~1.5e-162 m: the segment test must not divide by it
    for c, r in ((ORIGIN, 0.5), ((0.1, 0.0), 0.5), (ORIGIN, 0.0)):
        length, u = geodesic((1.0, gap), (1.0, 0.0), c, r)
        assert length == pytest.approx(gap, rel=1e-12)
        assert u == (0.0, 0.0) or math.hypot(*u) == pytest.approx(1.0)


@given(outside_points(n=2, margin=0.01), st.floats(-math.pi, math.pi))
@settings(max_examples=300, deadline=None)
def test_geodesic_direction_is_the_steepest_descent_of_its_length(sample, phi):
    c, r, (p, g) = sample
    assume(math.dist(p, g) > 0.05)
    length, u = geodesic(p, g, c, r)
    h = 1e-7
    along_u = (geodesic((p[0] + h * u[0], p[1] + h * u[1]), g, c, r)[0] - length) / h
    assert along_u == pytest.approx(-1.0, abs=1e-5)  # along the path: shorter at unit rate
    w = (math.cos(phi), math.sin(phi))
    along_w = (geodesic((p[0] + h * w[0], p[1] + h * w[1]), g, c, r)[0] - length) / h
    assert along_w >= -1.0 - 1e-5  # no direction does better (the length is 1-Lipschitz)


# --- the belief ----------------------------------------------------------------------------------------------------


@st.composite
def goal_sets(draw):
    k = draw(st.integers(1, 6))
    base = draw(st.floats(-math.pi, math.pi))
    goals = []
    for i in range(k):
        a = base + 2.0 * math.pi * i / k + draw(st.floats(-0.2, 0.2)) * math.pi / k
        rho = draw(st.floats(0.4, 1.0))
        goals.append((rho * math.cos(a), rho * math.sin(a)))
    return goals


observation = st.one_of(
    st.tuples(st.just("move"), st.floats(-math.pi, math.pi), st.floats(0.0, 1.3),  # a step up to 1.3 max speed
              st.floats(-50.0, 50.0), st.floats(-50.0, 50.0)),  # fmt: skip
    st.tuples(st.just("run"), st.floats(-math.pi, math.pi), st.integers(1, 300)),  # a long straight run
    st.tuples(st.just("jump"), st.floats(-1e6, 1e6), st.floats(-1e6, 1e6)),
    st.tuples(st.just("back"), st.floats(-1.0, 1.0), st.floats(-1.0, 1.0)),  # a jump back into the cell
    st.tuples(st.just("bad_p"), st.sampled_from([math.nan, math.inf, -math.inf])),
    st.tuples(st.just("bad_f"), st.sampled_from([math.nan, math.inf, -math.inf])),
)


def run_observations(b: GoalBelief, p, obs, step_m: float, keep_out_m: float = 0.0):
    """Feed `obs` (the `observation` strategy's draws) to b from p, checking at every period what holds for any
    input; moves are o[2] * step_m long up to o[2] = 1 and over max speed beyond. keep_out_m > 0: the grip
    stays at least that far from the origin (a move into the disc is not made; a jump there lands on its rim)."""
    K = len(b.goals_xy)
    step_max = b.cfg.max_speed_m_s * T
    rejected = 0
    moves = []
    for o in obs:  # a run: o[2] periods at full (allowed) speed, pushing along; it saturates the belief
        run = [("move", o[1], 1.0, 10.0 * math.cos(o[1]), 10.0 * math.sin(o[1]))] * o[2] if o[0] == "run" else [o]
        moves.extend(run)
    for o in moves:
        before = b.state
        f = (0.0, 0.0)
        if o[0] == "move":
            d = o[2] * step_m if o[2] <= 1.0 else o[2] * step_max
            q = (p[0] + d * math.cos(o[1]), p[1] + d * math.sin(o[1]))
            if math.hypot(*q) >= keep_out_m:
                p = q
            f, sent = (o[3], o[4]), p
        elif o[0] in ("jump", "back"):
            p = (o[1], o[2])
            rho = math.hypot(*p)
            if rho < keep_out_m:
                p = (keep_out_m, 0.0) if rho == 0.0 else (p[0] * keep_out_m / rho, p[1] * keep_out_m / rho)
            sent = p
        elif o[0] == "bad_p":
            sent = (o[1], p[1])
        else:
            sent, f = p, (o[1], 3.0)
        s = b.update(sent, f)
        assert len(s.belief) == K
        assert all(math.isfinite(x) and x > 0.0 for x in s.belief)
        assert math.fsum(s.belief) == pytest.approx(1.0, abs=1e-9)
        assert s.committed == -1 or 0 <= s.committed < K
        assert math.isnan(s.commit_time_s) == (s.committed == -1)
        if s.event == "rejected":
            rejected += 1
            assert (s.belief, s.committed) == (before.belief, before.committed)
            assert s.commit_time_s == before.commit_time_s or math.isnan(before.commit_time_s)
        if o[0] in ("bad_p", "bad_f") or (o[0] == "move" and o[2] > 1.0001 and math.hypot(*q) >= keep_out_m):
            assert s.event == "rejected"
        assert b.rejected == rejected
        yield s


@given(goal_sets(), st.sampled_from([0.0, 0.15]), st.floats(-1.0, 1.0), st.floats(-1.0, 1.0),
       st.lists(observation, min_size=1, max_size=60))  # fmt: skip
@settings(max_examples=100, deadline=None)
def test_belief_is_always_a_probability_vector(goals, column, x0, y0, obs):
    """Anywhere, even inside the column's disc, with NaN, inf, over-speed steps and huge jumps."""
    b = belief(goals, column)
    b.reset((x0, y0))
    for _ in run_observations(b, (x0, y0), obs, b.cfg.max_speed_m_s * T):
        pass


@given(goal_sets(), st.sampled_from([0.0, 0.15]), st.floats(-1.0, 1.0), st.floats(-1.0, 1.0),
       st.lists(observation, min_size=1, max_size=60))  # fmt: skip
@settings(max_examples=100, deadline=None)
def test_belief_stays_above_the_hazard_floor_outside_the_column(goals, column, x0, y0, obs):
    """Uniform prior, the grip outside the disc the paths avoid: every belief stays >= hT/K.

    Why: the mixing gives a_i >= (1-m) b_i + m/K (m = hT), an accepted step of d <= max_speed T changes each
    log-weight by at most beta d (V is 1-Lipschitz outside the disc) plus kappa T (1 - cos) <= 2 kappa T, so
    b_i' >= a_i exp(-G), G = 2 beta d + 2 kappa T; from b_i >= m/K, b_i' >= (2-m) exp(-G) m/K >= m/K while
    exp(-G) (2-m) >= 1. Steps are kept that short (the default 2 m/s already is); longer ones are rejected."""
    b = belief(goals, column)
    cfg, K = b.cfg, len(goals)
    m = cfg.switch_rate_per_s * T
    g_max = math.log(2.0 - m) * 0.999
    step_ok = (g_max - 2.0 * cfg.force_rate_per_s * T) / (2.0 * cfg.rationality_per_m * 1.001)
    step_m = min(cfg.max_speed_m_s * T, step_ok)
    keep_out = column + cfg.column_clearance_m + 1e-6 if column else 0.0
    rho = math.hypot(x0, y0)
    p = (x0, y0) if rho >= keep_out else ((keep_out, 0.0) if rho == 0.0 else (x0 * keep_out / rho, y0 * keep_out / rho))
    b.reset(p)
    floor = m / K * (1.0 - 1e-9)
    for s in run_observations(b, p, obs, step_m, keep_out):
        assert min(s.belief) >= floor


def straight_commit(goals, v, **kw):
    """Move from the origin along +x (toward goals[0]) at v; (the commit's period, its state, the belief)."""
    b = belief(goals, **kw)
    b.reset(ORIGIN)
    p = ORIGIN
    for n in range(1, 5000):
        p = (p[0] + v * T, 0.0)
        s = b.update(p, (5.0, 0.0))
        if s.event == "commit":
            return n, s, b
    raise AssertionError("no commitment")


@pytest.mark.parametrize("v", [0.05, 0.1, 0.25])
@pytest.mark.parametrize("thr", [0.8, 0.9, 0.99])
def test_straight_motion_commits_at_the_closed_form_time_without_mixing_or_push(v, thr):
    # goal 1 directly behind: theta = pi, each period adds exactly beta v T (1 - cos theta) to the log odds
    goals = [(1.0, 0.0), (-1.0, 0.0)]
    beta = 30.0
    n, s, _ = straight_commit(goals, v, switch_rate_per_s=0.0, force_rate_per_s=0.0, commit_threshold=thr,
                              decommit_threshold=0.5, rationality_per_m=beta, commit_hold_s=0.1)  # fmt: skip
    hold_n = round(0.1 / T)
    gain = beta * v * T * 2.0
    n_thr = math.ceil(logit(thr) / gain - 1e-9)  # the first period at or above the threshold
    assert n == n_thr + hold_n - 1  # ... and hold_n periods there, that one included
    t_formula = logit(thr) / (beta * v * 2.0) + 0.1
    assert s.commit_time_s == pytest.approx(n * T, abs=1e-12)
    assert abs(s.commit_time_s - t_formula) <= 2 * T
    assert s.committed == 0 and s.belief[0] >= thr


@given(st.floats(math.radians(45), math.radians(179)), st.floats(0.05, 0.25), st.floats(0.6, 1.5))
@settings(max_examples=40, deadline=None)
def test_straight_motion_commits_at_the_telescoped_log_odds_time(theta, v, dist_k):
    """Another goal at angle theta: the log odds after n periods telescope to beta (n v T - (D_k(0) - D_k(p_n)))."""
    k = (dist_k * math.cos(theta), dist_k * math.sin(theta))
    goals = [(2.0, 0.0), k]
    n, s, b = straight_commit(goals, v, switch_rate_per_s=0.0, force_rate_per_s=0.0)
    beta, thr = b.cfg.rationality_per_m, b.cfg.commit_threshold
    hold_n = round(b.cfg.commit_hold_s / T)
    L = [beta * (i * v * T - (dist_k - math.dist((i * v * T, 0.0), k))) for i in range(n + 1)]
    first = next(i for i, x in enumerate(L) if x >= logit(thr) - 1e-9)
    assert n == first + hold_n - 1 or (n == first + hold_n and abs(L[first] - logit(thr)) < 1e-9)
    # the way to k turns away as p advances (1 - cos grows): the initial angle's rate bounds the time from above
    assert s.commit_time_s <= logit(thr) / (beta * v * (1.0 - math.cos(theta))) + b.cfg.commit_hold_s + 2 * T
    assert s.committed == 0


@pytest.mark.parametrize("v", [0.05, 0.1, 0.25])
def test_straight_motion_commits_within_the_bounds_of_the_full_model(v):
    """Default hazard and push: per period the log odds gain exactly g = 2 beta v T + 2 kappa T (goal 1 behind,
    the push along the motion) and the mixing takes back between 0 and ln(1 + hT / (2 (1-hT) (1-thr)))."""
    goals = [(1.0, 0.0), (-1.0, 0.0)]
    cfg = GoalInferenceConfig()
    n, s, _ = straight_commit(goals, v)
    m = cfg.switch_rate_per_s * T
    g = 2.0 * cfg.rationality_per_m * v * T + 2.0 * cfg.force_rate_per_s * T
    loss = math.log1p(m / (2.0 * (1.0 - m) * (1.0 - cfg.commit_threshold)))
    hold_n = round(cfg.commit_hold_s / T)
    lo = math.ceil(logit(cfg.commit_threshold) / g - 1e-9) + hold_n - 1
    hi = math.ceil(logit(cfg.commit_threshold) / (g - loss)) + hold_n - 1
    assert lo <= n <= hi
    assert s.committed == 0 and s.commit_time_s == pytest.approx(n * T)


@pytest.mark.parametrize("column", [0.0, 0.15])
def test_mirror_symmetric_goals_never_commit(column):
    # goals mirrored about the x axis, the grip going back and forth along it (outside the column's disc)
    goals = [(-0.6, 0.5), (-0.6, -0.5)] if column else [(1.2, 0.5), (1.2, -0.5)]
    b = belief(goals, column)
    b.reset((0.3, 0.0))
    x, v = 0.3, 0.2 * T
    for i in range(4000):
        if not 0.3 <= x + v <= 0.9:
            v = -v
        x += v
        s = b.update((x, 0.0), (math.copysign(8.0, v), 0.0))
        assert s.committed == -1 and s.event == ""
        assert s.belief == pytest.approx((0.5, 0.5), abs=1e-9)


def test_bad_observations_hold_the_belief_and_a_jump_re_anchors():
    goals = [(1.0, 0.0), (0.0, 1.0), (-1.0, 0.0)]
    b = belief(goals)
    b.reset(ORIGIN)
    p, _ = drive(b, ORIGIN, goals[0], 0.1, 50)
    held = b.state
    assert held.belief[0] > 1.0 / 3.0
    bad = [((math.nan, p[1]), (1.0, 0.0)), ((p[0], math.inf), (1.0, 0.0)), (p, (math.nan, 0.0)),
           (p, (0.0, -math.inf)), ((-math.inf, math.nan), (math.inf, math.nan)),
           ((p[0] + 2.0 * T * 1.001, p[1]), (1.0, 0.0))]  # fmt: skip  # just faster than max_speed_m_s
    for i, (q, f) in enumerate(bad, start=1):
        s = b.update(q, f)
        assert s.event == "rejected" and b.rejected == i
        assert (s.belief, s.committed) == (held.belief, held.committed)
    # the glitch re-anchored at q: the next step is measured from there, exactly as from a fresh start at q
    q = bad[-1][0]
    jump = (q[0] + 0.5, q[1] - 0.4)
    assert b.update(jump, (1.0, 0.0)).event == "rejected" and b.rejected == len(bad) + 1
    after_jump = b.state.belief
    q2 = towards(jump, goals[1], 0.1 * T)
    s = b.update(q2, (0.0, 5.0))
    assert s.event == ""
    ref = belief(goals)
    ref.reset(jump)
    ref._b = list(after_jump)  # the same belief, anchored at the jump's position
    expected = ref.update(q2, (0.0, 5.0)).belief
    assert s.belief == pytest.approx(expected, rel=1e-12)
    assert max(abs(x - y) for x, y in zip(s.belief, after_jump)) < 0.01  # a small update, not the 0.5 m jump's


def test_a_jump_is_re_anchored_and_the_next_step_is_small_closed_form():
    goals = [(1.0, 0.0), (-1.0, 0.0)]
    b = belief(goals, switch_rate_per_s=0.0, force_rate_per_s=0.0)
    b.reset(ORIGIN)
    assert b.update((0.6, 0.0), (0.0, 0.0)).event == "rejected"  # 0.6 m in 4 ms: a glitch
    assert b.state.belief == (0.5, 0.5)
    s = b.update((0.601, 0.0), (0.0, 0.0))  # 1 mm from the new anchor: log odds +2 beta 1 mm
    assert logit(s.belief[0]) == pytest.approx(2.0 * b.cfg.rationality_per_m * 0.001, rel=1e-9)
    nan_start = belief(goals)
    nan_start.reset((math.nan, 0.0))  # no anchor: the first finite position anchors and is not used
    assert nan_start.update((0.1, 0.0), (0.0, 0.0)).event == "rejected"
    assert nan_start.update((0.1, 0.0), (0.0, 0.0)).event == ""


def test_decommit_after_a_sustained_push_elsewhere_then_commit_there():
    goals = [(0.8, 0.5), (0.8, -0.5)]
    b = belief(goals, 0.15)
    b.reset((0.3, 0.0))
    p, states = drive(b, (0.3, 0.0), goals[0], 0.1, 300)
    assert [s.event for s in states].count("commit") == 1 and b.state.committed == 0
    p, states = drive(b, p, goals[1], 0.1, 1500)
    events = [s.event for s in states]
    assert "decommit" in events and b.decommits == 1
    i_dec = events.index("decommit")
    # the committed goal's belief stayed below decommit_threshold for the decommit_hold_s just before
    hold = round(b.cfg.decommit_hold_s / T)
    assert all(s.belief[0] < b.cfg.decommit_threshold for s in states[i_dec - hold + 1:i_dec + 1])
    assert states[i_dec - hold].belief[0] >= b.cfg.decommit_threshold
    assert states[i_dec].committed == -1 and math.isnan(states[i_dec].commit_time_s)
    i_com = events.index("commit", i_dec)
    assert states[i_com].committed == 1 and b.state.committed == 1
    assert i_com - i_dec == round(b.cfg.commit_hold_s / T)  # already above commit_threshold: hold_n periods on
    assert states[i_com].commit_time_s == pytest.approx((300 + i_com + 1) * T)


def test_a_short_wobble_toward_another_goal_does_not_decommit():
    goals = [(0.8, 0.5), (0.8, -0.5)]
    b = belief(goals, 0.15)
    b.reset((0.3, 0.0))
    p, _ = drive(b, (0.3, 0.0), goals[0], 0.1, 300)
    assert b.state.committed == 0
    hold = round(b.cfg.decommit_hold_s / T)
    runs = []
    for _ in range(2):  # two wobbles, each below the threshold for less than the hold, together for more
        below = 0
        while below < int(0.3 * hold):  # toward goal 1 until goal 0's belief has been low a while
            p, (s,) = drive(b, p, goals[1], 0.1, 1)
            below = below + 1 if s.belief[0] < b.cfg.decommit_threshold else 0
        p, states = drive(b, p, goals[0], 0.1, 400)  # back toward goal 0: the belief recovers
        run = below
        for s in states:
            if s.belief[0] >= b.cfg.decommit_threshold:
                break
            run += 1
        runs.append(run)
        assert all(s.committed == 0 and s.event == "" for s in states)
        assert states[-1].belief[0] > b.cfg.commit_threshold
    assert all(0.3 * hold <= r < hold for r in runs) and sum(runs) >= hold  # the count restarts in between
    assert b.decommits == 0


@pytest.mark.parametrize("K", [2, 3, 5])
def test_without_evidence_a_prior_relaxes_to_uniform_only_through_the_hazard(K):
    goals = [(math.cos(2 * math.pi * i / K), math.sin(2 * math.pi * i / K)) for i in range(K)]
    prior = tuple(float(i + 1) ** 2 for i in range(K))
    b = belief(goals, 0.15, prior=prior)
    p = (0.5, 0.3)
    b.reset(p)
    b0 = [w / sum(prior) for w in prior]
    assert b.state.belief == pytest.approx(b0, rel=1e-12)
    m = b.cfg.switch_rate_per_s * T
    s = b.update(p, (0.5, -0.3))  # below the 1 N deadband, no motion
    assert s.belief == pytest.approx([(1 - m) * x + m / K for x in b0], rel=1e-12)
    for _ in range(499):
        s = b.update(p, (0.0, 0.0))
    n = 500
    assert s.belief == pytest.approx([1 / K + (1 - m) ** n * (x - 1 / K) for x in b0], rel=1e-10)
    assert s.committed == -1


def test_a_push_without_motion_is_evidence_at_rate_kappa():
    goals = [(1.0, 0.0), (0.0, 1.0), (-1.0, 0.0)]
    b = belief(goals)
    p = (0.1, 0.1)
    b.reset(p)
    f = (3.0, 4.0)
    s = b.update(p, f)
    kT, m = b.cfg.force_rate_per_s * T, b.cfg.switch_rate_per_s * T
    w = []
    for g in goals:
        d = math.dist(p, g)
        cos = (f[0] * (g[0] - p[0]) + f[1] * (g[1] - p[1])) / (5.0 * d)
        w.append(((1 - m) / 3 + m / 3) * math.exp(kT * (cos - 1.0)))
    assert s.belief == pytest.approx([x / sum(w) for x in w], rel=1e-12)


@pytest.mark.parametrize("case", ["large_beta", "small_prior", "inside_disc"])
def test_the_posterior_may_fall_below_the_hazard_floor_the_next_prior_does_not(case):
    goals = [(1.0, 0.0), (-1.0, 0.0)]
    if case == "inside_disc":  # default config; near the column's axis an 8 mm step swings the rim point round
        b = belief([(0.5, 0.0), (-1.0, 0.0)], 0.15)
        b.reset((0.0, 0.015625))
        s = b.update((0.008, 0.015625), (0.0, 0.0))
    elif case == "large_beta":
        b = belief(goals, rationality_per_m=200.0)
        b.reset((-0.5, 0.0))
        x = -0.5
        for _ in range(100):  # within max_speed_m_s, straight at goal 0, away from goal 1
            x += 0.0079
            s = b.update((x, 0.0), (1.0, 0.0))
    else:
        b = belief(goals, prior=(1.0, 1e-12))
        b.reset(ORIGIN)
        s = b.update((0.001, 0.0), (0.0, 0.0))
    # the documented floor is the prior's of each observation, not the posterior's: strong evidence against a goal
    # takes it below hT/K, and the next observation's mixing lifts it back to at least hT/K
    floor = b.cfg.switch_rate_per_s * T / 2
    assert min(s.belief) < floor
    mixed = [(1 - 2 * floor) * x + floor for x in s.belief]
    assert min(mixed) >= floor * (1 - 1e-12)


@pytest.mark.parametrize("case", ["huge_position", "huge_force"])
def test_finite_but_huge_observations_keep_a_probability_vector(case):
    b = belief([(1.0, 1.0), (-1.0, 0.0)])
    b.reset(ORIGIN)
    if case == "huge_position":  # twice the same (finite) point: a displacement of 0, accepted
        b.update((1.5e308, 1.5e308), (0.0, 0.0))
        s = b.update((1.5e308, 1.5e308), (0.0, 0.0))
    else:  # a finite force whose norm overflows
        s = b.update(ORIGIN, (1.7e308, 1.7e308))
    assert all(math.isfinite(x) for x in s.belief)
    assert math.fsum(s.belief) == pytest.approx(1.0)
    assert s.event == "rejected" and s.belief == (0.5, 0.5)  # an overflowing observation is not evidence


# --- configuration ---------------------------------------------------------------------------------------------

GOALS3 = ((0.5, 0.3, 0.4), (0.0, 0.6, 0.4), (-0.4, 0.4, 0.3))


@pytest.mark.parametrize("kw, key", [
    ({"commit_threshold": 0.5}, "commit_threshold"),
    ({"commit_threshold": 0.3}, "commit_threshold"),
    ({"commit_threshold": 1.0}, "commit_threshold"),
    ({"commit_threshold": math.nan}, "commit_threshold"),
    ({"decommit_threshold": 0.9}, "decommit_threshold"),  # == commit_threshold
    ({"commit_threshold": 0.7, "decommit_threshold": 0.8}, "decommit_threshold"),
    ({"decommit_threshold": 0.0}, "decommit_threshold"),
    ({"prior": (1.0, 2.0)}, "prior"),
    ({"prior": (1.0, 2.0, 3.0, 4.0)}, "prior"),
    ({"prior": (1.0, 0.0, 3.0)}, "prior[1]"),
    ({"prior": (1.0, 2.0, -3.0)}, "prior[2]"),
    ({"rationality_per_m": -1.0}, "rationality_per_m"),
    ({"force_rate_per_s": -0.1}, "force_rate_per_s"),
    ({"switch_rate_per_s": -0.01}, "switch_rate_per_s"),
    ({"commit_hold_s": -0.1}, "commit_hold_s"),
    ({"decommit_hold_s": math.inf}, "decommit_hold_s"),
    ({"max_speed_m_s": 0.0}, "max_speed_m_s"),
    ({"column_clearance_m": -0.01}, "column_clearance_m"),
])  # fmt: skip
def test_goal_inference_config_rejects_bad_values_naming_the_key(kw, key):
    with pytest.raises(ConfigError, match=r"(^|\W)" + key.replace("[", r"\[").replace("]", r"\]") + "="):
        GoalInferenceConfig(goals_world_m=GOALS3, **kw)
    GoalInferenceConfig(goals_world_m=GOALS3, prior=(1.0, 2.0, 3.0))  # the valid neighbour


def test_multi_goal_config_checks_the_goals():
    with pytest.raises(ConfigError, match="goals_world_m"):
        ControllerConfig.multi_goal([])
    # cylinder 0.15 m + clearance 0.10 m: a goal 0.2 m from the axis is inside the disc the paths avoid
    with pytest.raises(ConfigError, match=r"goals_world_m\[1\]"):
        ControllerConfig.multi_goal([(0.5, 0.3, 0.4), (0.2, 0.0, 0.4), (-0.4, 0.4, 0.3)])
    with pytest.raises(ConfigError, match=r"goals_world_m\[2\] and \[0\]"):  # 2 goal_radius_m = 0.02 m
        ControllerConfig.multi_goal([(0.5, 0.3, 0.4), (0.0, 0.6, 0.4), (0.5, 0.315, 0.1)])
    with pytest.raises(ConfigError, match=r"goals_world_m\[1\]"):
        ControllerConfig.multi_goal([(0.5, 0.3, 0.4), (0.5, math.nan, 0.4)])
    with pytest.raises(ConfigError, match="commit_threshold"):
        ControllerConfig.multi_goal(GOALS3, commit_threshold=0.4)
    cfg = ControllerConfig.multi_goal(GOALS3, commit_threshold=0.95)
    assert cfg.admittance.law == "multi_goal" and cfg.goal_inference.goals_world_m == GOALS3
    assert cfg.goal_inference.commit_threshold == 0.95
    ControllerConfig.multi_goal([(0.5, 0.3, 0.4), (0.5, 0.325, 0.4)])  # 25 mm apart: fine


def test_multi_goal_config_toml_round_trip():
    cfg = ControllerConfig.multi_goal(GOALS3, prior=(1.0, 2.0, 0.5), commit_threshold=0.95, switch_rate_per_s=0.1)
    text = cfg.dumps()
    assert "multi_goal" in text and "goals_world_m" in text
    back = ControllerConfig.loads(text)
    assert back == cfg
    assert back.goal_inference.goals_world_m == GOALS3 and back.goal_inference.prior == (1.0, 2.0, 0.5)


# --- the law in the controller --------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def kin():
    from controller.kinematics import Kinematics

    return Kinematics()


GOALS_CTL = ((0.5, 0.45, 0.45), (0.5, -0.45, 0.45))


class Rig:
    """The controller, a perfect servo (measured q = last q_ref) and a clock; no sensor bias."""

    def __init__(self, kin, cfg, goal):
        from controller.controller import AdmittanceController

        self.kin = kin
        self.ctl = AdmittanceController(cfg, kin)
        self.q = kin.home_q_rad.copy()
        self.k = 0
        self.ctl.tare(self.reading(np.zeros(3)), self.q)
        self.ctl.reset(self.q, np.asarray(goal, float), 0.0)

    def reading(self, f_hand_world):
        from controller.force import G_WORLD_M_S2

        R = self.kin.compute(self.q).R_world_sensor
        F = R.T @ (np.asarray(f_hand_world, float) + self.kin.handle_mass_kg * G_WORLD_M_S2)
        return np.concatenate([F, np.zeros(3)])

    def step(self, f_hand_world):
        from controller.types import Measurement

        self.k += 1
        t = self.k * T
        res = self.ctl.step(Measurement(t, self.reading(f_hand_world), t, self.q, np.zeros(6)))
        self.q = res.command.q_ref_rad
        return res


def same_law(a, b) -> bool:
    """Field by field (nan equal to nan), but for the QP's measured solve time."""
    for x, y in zip(a._replace(qp_solve_us=0.0), b._replace(qp_solve_us=0.0), strict=True):
        if isinstance(x, float) and math.isnan(x):
            if not (isinstance(y, float) and math.isnan(y)):
                return False
        elif x != y:
            return False
    return True


def test_multi_goal_law_ignores_the_goal_given_to_reset_and_set_goal(kin):
    cfg = ControllerConfig.multi_goal(GOALS_CTL)
    a = Rig(kin, cfg, GOALS_CTL[1])
    b = Rig(kin, cfg, (0.0, -0.6, 0.9))  # another, not even a candidate
    assert same_law(a.ctl.law.last, b.ctl.law.last)
    forces = [np.array([2.0 * math.sin(0.02 * i), 12.0, 0.0]) for i in range(220)]
    for i, f in enumerate(forces):
        if i == 150:
            b.ctl.set_goal(np.array([0.3, -0.5, 0.5]))  # ignored as well
        ra, rb = a.step(f), b.step(f)
        assert same_law(ra.diag.law, rb.diag.law), i
        np.testing.assert_array_equal(ra.command.q_ref_rad, rb.command.q_ref_rad)
    assert ra.diag.law.committed_goal == 0  # it did commit, to the goal pushed at (not the reset's goal)


def test_multi_goal_law_is_isotropic_d_min_while_free_then_commits(kin):
    cfg = ControllerConfig.multi_goal(GOALS_CTL)
    rig = Rig(kin, cfg, GOALS_CTL[0])
    d_min = cfg.vaf.d_min_Ns_per_m
    m_free = d_min / cfg.vaf.bandwidth_rad_s
    first = rig.ctl.law.last
    assert first.goal_belief == pytest.approx((0.5, 0.5)) and first.committed_goal == -1
    commit_k = None
    for _ in range(400):
        law = rig.step(np.array([0.0, -12.0, 0.0])).diag.law  # toward goal 1
        assert len(law.goal_belief) == 2 and math.fsum(law.goal_belief) == pytest.approx(1.0, abs=1e-9)
        if law.committed_goal == -1:
            assert commit_k is None  # no de-commitment under a steady push
            assert (law.m_xy_kg, law.d_xy_Ns_per_m) == (m_free, d_min)
            assert law.d_semi_axes_Ns_per_m == (d_min, d_min, d_min)
            assert (law.m_z_kg, law.d_z_Ns_per_m) == (cfg.admittance.m_z_kg, cfg.admittance.d_z_Ns_per_m)
            assert math.isnan(law.commit_time_s)
        else:
            assert law.committed_goal == 1
            assert math.isfinite(law.commit_time_s)
            if commit_k is None:
                commit_k = rig.k
                assert law.commit_time_s == pytest.approx(rig.k * T)  # every step updated the law
            assert law.commit_time_s == pytest.approx(commit_k * T)
            assert law.goal_belief[1] > 0.5
    assert commit_k is not None and commit_k < 200
    assert law.d_xy_Ns_per_m >= d_min  # the VAF now
