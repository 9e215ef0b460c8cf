"""The energy tank that keeps the time-varying admittance passive (controller/energy_tank.py), alone, driven with the
admittance filter exactly as the controller drives it, and inside the controller."""

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import find, given, settings
from hypothesis import strategies as st
from scipy import integrate

from controller.admittance import AdmittanceFilter
from controller.config import ControllerConfig, VafConfig
from controller.controller import AdmittanceController
from controller.energy_tank import EnergyTank, EnergyTankConfig, integral_of_velocity
from controller.errors import ConfigError
from controller.force import G_WORLD_M_S2
from controller.kinematics import Kinematics
from controller.oscillation_monitor import OscillationConfig
from controller.types import Measurement

T = 0.004
EMPTY = EnergyTankConfig(enabled=True, initial_J=0.05, floor_J=0.05, capacity_J=2.0)  # nothing to pay with


def v_exact(t, v0, f, m, d):
    """The solution of m v' + d v = f, v(0) = v0, f constant."""
    return f / d + (v0 - f / d) * math.exp(-d * t / m)


def energy(v, m_xy, m_z) -> float:
    """H = ½ m_xy |v_xy|² + ½ m_z v_z²."""
    return 0.5 * m_xy * (v[0] ** 2 + v[1] ** 2) + 0.5 * m_z * v[2] ** 2


# --- 1. the closed form ∫v dt and the ZOH step -----------------------------------------------------------------


CASES = [  # (v0, f, m, d): light and heavy, slow and fast, starting at rest, above and against the force
    (0.0, 20.0, 10.0, 100.0),
    (0.3, -50.0, 0.5, 600.0),
    (-1.2, 200.0, 80.0, 5.0),
    (2.0, 0.0, 25.0, 250.0),
    (0.05, 1.0, 1.0, 5.0),
    (-0.4, -150.0, 40.0, 400.0),
]


@pytest.mark.parametrize(("v0", "f", "m", "d"), CASES)
def test_integral_of_velocity_equals_a_fine_numerical_integral_of_the_exact_solution(v0, f, m, d):
    numeric, err = integrate.quad(v_exact, 0.0, T, args=(v0, f, m, d), epsabs=0.0, epsrel=1e-12)
    assert integral_of_velocity(v0, f, m, d, T) == pytest.approx(numeric, rel=1e-10, abs=1e-16)
    # and for a period far longer than the time constant (the e^{-dT/m} term is gone: ∫v -> f T / d + (v0 - f/d) m/d)
    long_T = 50.0 * m / d
    numeric_long, _ = integrate.quad(v_exact, 0.0, long_T, args=(v0, f, m, d), epsabs=0.0, epsrel=1e-13, limit=200)
    assert integral_of_velocity(v0, f, m, d, long_T) == pytest.approx(numeric_long, rel=1e-9, abs=1e-12)


@pytest.mark.parametrize(("v0", "f", "m", "d"), CASES)
def test_the_zoh_filter_step_lands_on_the_exact_solution_at_T(v0, f, m, d):
    filt = AdmittanceFilter(T)
    filt.set_velocity((v0, -v0, 2.0 * v0))
    m_z, d_z = 2.0 * m, 0.5 * d
    v1 = filt.step(np.array([f, -f, 0.5 * f]), m, d, m_z, d_z)
    assert v1[0] == pytest.approx(v_exact(T, v0, f, m, d), rel=1e-12, abs=1e-15)
    assert v1[1] == pytest.approx(v_exact(T, -v0, -f, m, d), rel=1e-12, abs=1e-15)
    assert v1[2] == pytest.approx(v_exact(T, 2.0 * v0, 0.5 * f, m_z, d_z), rel=1e-12, abs=1e-15)


@settings(max_examples=200, deadline=None)
@given(v0=st.floats(-5.0, 5.0), f=st.floats(-200.0, 200.0), m=st.floats(0.5, 80.0), d=st.floats(5.0, 600.0))
def test_integral_of_velocity_satisfies_the_momentum_balance_of_the_zoh_step(v0, f, m, d):
    # integrating m v' + d v = f over the period: m (v(T) - v0) + d ∫v dt = f T, with v(T) the filter's step
    filt = AdmittanceFilter(T)
    filt.set_velocity((v0, 0.0, 0.0))
    vT = filt.step(np.array([f, 0.0, 0.0]), m, d, m, d)[0]
    integral = integral_of_velocity(v0, f, m, d, T)
    scale = m * (abs(v0) + abs(vT)) + abs(f) * T + 1e-12
    assert abs(m * (vT - v0) + d * integral - f * T) <= 1e-12 * scale
    numeric, _ = integrate.quad(v_exact, 0.0, T, args=(v0, f, m, d), epsabs=0.0, epsrel=1e-12)
    assert integral == pytest.approx(numeric, rel=1e-9, abs=1e-14)


@settings(max_examples=100, deadline=None)
@given(v0=st.tuples(*[st.floats(-2.0, 2.0)] * 3), f=st.tuples(*[st.floats(-200.0, 200.0)] * 3),
       m_xy=st.floats(0.5, 80.0), d_xy=st.floats(5.0, 600.0), m_z=st.floats(0.5, 80.0), d_z=st.floats(5.0, 600.0))
def test_fill_adds_exactly_the_dissipated_energy_d_integral_of_v_squared(v0, f, m_xy, d_xy, m_z, d_z):
    cfg = EnergyTankConfig(enabled=True, initial_J=0.0, floor_J=0.0, capacity_J=1e9)  # never capped
    tank = EnergyTank(cfg, T)
    filt = AdmittanceFilter(T)
    filt.set_velocity(v0)
    v1 = filt.step(np.array(f), m_xy, d_xy, m_z, d_z)
    w_f = tank.fill(f, v0, v1, m_xy, d_xy, m_z, d_z)
    params = [(m_xy, d_xy), (m_xy, d_xy), (m_z, d_z)]
    work = sum(fi * integrate.quad(v_exact, 0.0, T, args=(vi, fi, m, d), epsrel=1e-13)[0]
               for fi, vi, (m, d) in zip(f, v0, params))
    dissipated = sum(d * integrate.quad(lambda t, vi=vi, fi=fi, m=m, d=d: v_exact(t, vi, fi, m, d) ** 2, 0.0, T,
                                        epsrel=1e-13)[0] for fi, vi, (m, d) in zip(f, v0, params))
    scale = sum(abs(fi) * (abs(vi) + abs(fi) / d) * T for fi, vi, (m, d) in zip(f, v0, params)) + 1e-12
    assert w_f == pytest.approx(work, rel=1e-9, abs=1e-12 * scale)
    assert tank.level_J == pytest.approx(dissipated, rel=1e-6, abs=1e-10 * scale)  # D = W_f - ΔH = ∫ d v² dt


# --- 2. passivity of the filter with its tank, driven as the controller drives it --------------------------------


def drive(history, cfg: EnergyTankConfig | None):
    """Per period, as AdmittanceController.step: admit the masses at the filter's current velocity, step the filter
    with the admitted masses and the law's d, then fill. Yields (H, tank level, sum W_f) after every period, and
    the masses the filter ran with; H with those masses. `cfg=None`: no tank (level 0)."""
    filt = AdmittanceFilter(T)
    tank = EnergyTank(cfg, T) if cfg is not None else None
    work = 0.0
    for f, m_xy, d_xy, m_z, d_z in history:
        v = filt.velocity
        if tank is not None:
            m_xy, m_z = tank.admit(v, m_xy, m_z)
        v_after = filt.step(np.array(f), m_xy, d_xy, m_z, d_z)
        if tank is not None:
            w_f = tank.fill(f, v, v_after, m_xy, d_xy, m_z, d_z)
        else:
            w_f = (f[0] * integral_of_velocity(v[0], f[0], m_xy, d_xy, T)
                   + f[1] * integral_of_velocity(v[1], f[1], m_xy, d_xy, T)
                   + f[2] * integral_of_velocity(v[2], f[2], m_z, d_z, T))  # fmt: skip
        # the same work from the momentum balance m (v_after - v) + d ∫v dt = f T (independent of integral_of_velocity)
        w_balance = sum(fi * (fi * T - m * (va - vb)) / d
                        for fi, vb, va, m, d in zip(f, v, v_after, (m_xy, m_xy, m_z), (d_xy, d_xy, d_z)))
        assert abs(w_f - w_balance) <= 1e-9 * max(1.0, abs(w_f))
        work += w_f
        yield energy(v_after, m_xy, m_z), (tank.level_J if tank is not None else 0.0), work, (m_xy, m_z)


def passivity_violation(history, cfg: EnergyTankConfig | None) -> float:
    """The largest H_k + tank_k - (H_0 + tank_0 + sum W_f) over the history, beyond a 1e-9-relative tolerance
    (the energy scale: the largest |H| and the force's total |work|); > 0: not passive."""
    tank0 = cfg.initial_J if cfg is not None else 0.0  # H_0 = 0: the filter starts at rest
    worst = -math.inf
    scale = 1.0
    for H, level, work, _ in drive(history, cfg):
        scale = max(scale, H, abs(work))
        worst = max(worst, H + level - (tank0 + work) - 1e-9 * scale)
    return worst


forces = st.tuples(*[st.floats(-200.0, 200.0)] * 3)
masses = st.floats(0.5, 80.0)
dampings = st.floats(5.0, 600.0)
# segments of 1..25 periods with constant force and parameters: 1 = jumping every period, longer = building speed
segments = st.lists(st.tuples(st.integers(1, 25), forces, masses, dampings, masses, dampings), min_size=1, max_size=12)


def expand(segs):
    return [(f, m_xy, d_xy, m_z, d_z) for n, f, m_xy, d_xy, m_z, d_z in segs for _ in range(n)]


@st.composite
def tank_configs(draw):
    floor = draw(st.floats(0.0, 1.0))
    capacity = floor + draw(st.floats(1e-3, 5.0))
    initial = draw(st.floats(floor, capacity))
    fill_fraction = draw(st.floats(1e-3, 1.0))
    return EnergyTankConfig(enabled=True, initial_J=initial, floor_J=floor, capacity_J=capacity, fill_fraction=fill_fraction)


@settings(max_examples=300, deadline=None)
@given(segs=segments, cfg=st.one_of(st.just(EnergyTankConfig(enabled=True)), st.just(EMPTY), tank_configs()))
def test_the_filter_with_its_tank_is_passive_and_the_tank_stays_within_floor_and_capacity(segs, cfg):
    history = expand(segs)
    tank0 = cfg.initial_J
    scale = 1.0
    for k, ((H, level, work, (m_xy, m_z)), (_, m_xy_asked, _, m_z_asked, _)) in enumerate(zip(drive(history, cfg), history)):
        assert cfg.floor_J <= level <= cfg.capacity_J, f"period {k}: level {level} outside [floor, capacity]"
        assert 0.0 < m_xy and 0.0 < m_z
        assert m_xy <= m_xy_asked and m_z <= m_z_asked  # the tank only ever holds a mass back, never adds
        scale = max(scale, H, abs(work))
        assert H + level <= tank0 + work + 1e-9 * scale, f"period {k}: H + tank exceeds H_0 + tank_0 + sum W_f"


@settings(max_examples=100, deadline=None)
@given(segs=segments)
def test_with_constant_masses_the_tank_never_refuses_and_changes_nothing(segs):
    history = [(f, 10.0, d_xy, 25.0, d_z) for f, _, d_xy, _, d_z in expand(segs)]
    for _, _, _, masses_used in drive(history, EMPTY):
        assert masses_used == (10.0, 25.0)


# --- 3. without the tank the same inequality fails ---------------------------------------------------------------


SPEED_THEN_HEAVY = [((200.0, 0.0, 0.0), 0.5, 5.0, 0.5, 5.0)] * 100 + [((0.0, 0.0, 0.0), 80.0, 600.0, 80.0, 600.0)] * 5


def test_without_the_tank_a_mass_increase_at_high_speed_breaks_passivity():
    # 0.4 s of 200 N on 0.5 kg / 5 N·s/m: v ≈ 39 m/s; then the mass jumps to 80 kg at that speed
    assert passivity_violation(SPEED_THEN_HEAVY, None) > 1e4  # ½ (80 - 0.5) 39² ≈ 6e4 J from nowhere
    assert passivity_violation(SPEED_THEN_HEAVY, EnergyTankConfig(enabled=True)) <= 0.0
    assert passivity_violation(SPEED_THEN_HEAVY, EMPTY) <= 0.0


def test_without_the_tank_the_property_tests_histories_contain_violations():
    # the strategy of the passivity test finds a history (e.g. a push, then a heavier mass) that breaks the inequality
    # without the tank; the same history with the tank is passive
    history = expand(find(segments, lambda segs: passivity_violation(expand(segs), None) > 0.0,
                          settings=settings(max_examples=2000, database=None)))
    assert passivity_violation(history, None) > 0.0
    assert passivity_violation(history, EMPTY) <= 0.0
    assert passivity_violation(history, EnergyTankConfig(enabled=True)) <= 0.0


# --- 4. refusal --------------------------------------------------------------------------------------------------


def primed(cfg: EnergyTankConfig = EMPTY, m_xy: float = 10.0, m_z: float = 25.0) -> EnergyTank:
    """A tank whose first period (after reset: always admitted) has run with (m_xy, m_z)."""
    tank = EnergyTank(cfg, T)
    assert tank.admit((0.0, 0.0, 0.0), m_xy, m_z) == (m_xy, m_z)
    return tank


def test_an_empty_tank_refuses_a_mass_increase_at_speed():
    tank = primed()
    v = (0.1, -0.2, 0.3)
    assert tank.admit(v, 20.0, 40.0) == (10.0, 25.0)  # masses unchanged
    cost = 0.5 * (20.0 - 10.0) * (0.1**2 + 0.2**2) + 0.5 * (40.0 - 25.0) * 0.3**2  # 0.25 + 0.675 J
    report = tank.report
    assert report.refusals == 1
    assert report.refused_W == pytest.approx(cost / T, rel=1e-12)  # 231.25 W
    assert report.level_J == EMPTY.floor_J
    assert tank.admit(v, 20.0, 40.0) == (10.0, 25.0)  # still refused: it is compared with what actually ran
    assert tank.report.refusals == 2
    assert tank.admit(v, 10.0, 25.0) == (10.0, 25.0)  # no increase: no refusal this period
    assert tank.report.refused_W == 0.0 and tank.report.refusals == 2


def test_an_increase_on_one_axis_group_is_refused_while_a_decrease_on_the_other_passes():
    tank = primed()
    v = (0.3, 0.0, 0.5)
    assert tank.admit(v, 30.0, 5.0) == (10.0, 5.0)
    assert tank.report.refused_W == pytest.approx(0.5 * 20.0 * 0.09 / T, rel=1e-12)
    assert tank.report.refusals == 1


def test_a_partly_filled_tank_pays_for_part_of_the_increase():
    cfg = EnergyTankConfig(enabled=True, initial_J=0.15, floor_J=0.05, capacity_J=2.0)  # 0.1 J available
    tank = primed(cfg)
    v = (0.1, 0.2, 0.0)  # |v_xy|² = 0.05: asking 10 -> 20 kg costs 0.25 J
    m_xy, m_z = tank.admit(v, 20.0, 25.0)
    assert m_xy == pytest.approx(10.0 + 2.0 * 0.1 / 0.05, rel=1e-12)  # m_old + 2 (level - floor) / |v|² = 14 kg
    assert m_z == 25.0
    assert tank.level_J == pytest.approx(cfg.floor_J, abs=1e-15)
    assert tank.report.refused_W == pytest.approx((0.25 - 0.1) / T, rel=1e-12)
    assert tank.report.refusals == 1
    # both groups increasing: each moves by the same share of its increase
    tank = primed(cfg)
    v = (0.2, 0.0, 0.2)  # costs 0.5·10·0.04 + 0.5·15·0.04 = 0.2 + 0.3 J; 0.1 J available: share 0.2
    m_xy, m_z = tank.admit(v, 20.0, 40.0)
    assert (m_xy, m_z) == (pytest.approx(12.0, rel=1e-12), pytest.approx(28.0, rel=1e-12))
    assert tank.report.refused_W == pytest.approx(0.4 / T, rel=1e-12)


def test_a_full_enough_tank_pays_for_the_whole_increase():
    cfg = EnergyTankConfig(enabled=True, initial_J=1.0, floor_J=0.05, capacity_J=2.0)
    tank = primed(cfg)
    assert tank.admit((0.1, 0.2, 0.3), 20.0, 40.0) == (20.0, 40.0)
    assert tank.level_J == pytest.approx(1.0 - 0.925, rel=1e-12)
    assert tank.report.refused_W == 0.0 and tank.report.refusals == 0


@settings(max_examples=200, deadline=None)
@given(v=st.tuples(*[st.floats(-3.0, 3.0)] * 3), m_xy0=masses, m_z0=masses, shrink_xy=st.floats(0.01, 1.0),
       shrink_z=st.floats(0.01, 1.0), cfg=st.sampled_from([EMPTY, EnergyTankConfig(enabled=True)]))
def test_a_mass_decrease_is_always_admitted_and_free(v, m_xy0, m_z0, shrink_xy, shrink_z, cfg):
    tank = primed(cfg, m_xy0, m_z0)
    asked = (m_xy0 * shrink_xy, m_z0 * shrink_z)
    assert tank.admit(v, *asked) == asked
    assert tank.level_J == cfg.initial_J
    assert tank.report.refusals == 0 and tank.report.refused_W == 0.0


@settings(max_examples=100, deadline=None)
@given(m_xy0=masses, m_z0=masses, m_xy=masses, m_z=masses)
def test_at_zero_velocity_any_mass_change_is_free(m_xy0, m_z0, m_xy, m_z):
    tank = primed(EMPTY, m_xy0, m_z0)
    assert tank.admit((0.0, 0.0, 0.0), m_xy, m_z) == (m_xy, m_z)
    assert tank.level_J == EMPTY.floor_J
    assert tank.report.refusals == 0 and tank.report.refused_W == 0.0


def test_reset_refills_to_the_initial_level_and_clears_the_refusals():
    tank = primed(EnergyTankConfig(enabled=True, initial_J=0.3))
    tank.admit((1.0, 0.0, 0.0), 80.0, 25.0)  # costs 35 J: refused, the tank drained to its floor
    assert tank.report.refusals == 1 and tank.level_J == pytest.approx(0.05)
    tank.reset()
    assert tank.level_J == 0.3 and tank.report == (0.3, 0.0, 0)
    assert tank.admit((1.0, 0.0, 0.0), 80.0, 25.0) == (80.0, 25.0)  # the first period after reset: as asked


# --- 5. configuration --------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("kwargs", "key"),
    [
        ({"floor_J": 2.0, "capacity_J": 2.0, "initial_J": 2.0}, "floor_J"),
        ({"floor_J": 3.0, "capacity_J": 2.0, "initial_J": 2.0}, "floor_J"),
        ({"floor_J": -0.1, "initial_J": 0.5}, "floor_J"),
        ({"initial_J": 0.01}, "initial_J"),  # below the default floor 0.05
        ({"initial_J": 2.5}, "initial_J"),  # above the default capacity 2
        ({"initial_J": math.nan}, "initial_J"),
        ({"fill_fraction": 0.0}, "fill_fraction"),
        ({"fill_fraction": 1.5}, "fill_fraction"),
        ({"fill_fraction": -0.5}, "fill_fraction"),
        ({"enabled": 1}, "enabled"),
    ],
)
def test_invalid_tank_settings_name_the_key(kwargs, key):
    with pytest.raises(ConfigError, match=key):
        EnergyTankConfig(**kwargs)


def test_tank_settings_at_their_bounds_are_accepted():
    EnergyTankConfig(initial_J=0.05, floor_J=0.05)  # empty
    EnergyTankConfig(initial_J=2.0)  # full
    EnergyTankConfig(floor_J=0.0, initial_J=0.0, fill_fraction=1.0)
    EnergyTankConfig(fill_fraction=1e-6)


def test_invalid_tank_settings_in_a_controller_config_name_the_section_and_key():
    with pytest.raises(ConfigError, match=r"tank.*fill_fraction"):
        ControllerConfig.from_dict({"tank": {"enabled": True, "fill_fraction": 0.0}})
    with pytest.raises(ConfigError, match=r"tank.*floor_J"):
        ControllerConfig.from_dict({"tank": {"floor_J": 5.0}})


# --- 6. in the controller ----------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def kin():
    return Kinematics()


class Rig:
    """A controller, a perfect servo (measured q = last q_ref) and a clock."""

    def __init__(self, kin, cfg: ControllerConfig) -> None:
        self.kin = kin
        self.ctl = AdmittanceController(cfg, kin)
        self.q = kin.home_q_rad.copy()
        p0 = kin.compute(self.q).p_world_grip
        self.k = 0
        self.ctl.tare(self.reading((0.0, 0.0, 0.0)), self.q)
        self.ctl.reset(self.q, np.array([0.0, 0.5, p0[2]]), 0.0)

    def reading(self, f_hand_world) -> np.ndarray:
        R = self.kin.compute(self.q).R_world_sensor
        F = R.T @ (np.asarray(f_hand_world, float) + self.kin.handle_mass_kg * G_WORLD_M_S2)
        return np.concatenate([F, np.zeros(3)])

    def step(self, f_hand_world):
        self.k += 1
        t = self.k * T
        res = self.ctl.step(Measurement(t, self.reading(f_hand_world), t, self.q, np.zeros(6)))
        self.q = res.command.q_ref_rad
        return res


def minimum_jerk(s: float) -> float:
    s = min(max(s, 0.0), 1.0)
    return s * s * s * (10.0 - 15.0 * s + 6.0 * s * s)


def turning_push(k: int) -> tuple[float, float, float]:
    """A push that ramps up toward the goal and, every 0.4 s, turns abruptly across it and back (the VAF's mass
    jumps from d_min/bandwidth toward d_max/bandwidth while moving), with some vertical force."""
    t = k * T
    mag = 25.0 * minimum_jerk(t / 0.4)
    angle = 0.75 * math.pi - (0.5 * math.pi if int(t / 0.4) % 2 else 0.0)  # the goal lies at 135° from the start
    return (mag * math.cos(angle), mag * math.sin(angle), 8.0 * math.sin(2.0 * math.pi * 0.5 * t))


def test_in_the_controller_the_tank_level_stays_within_floor_and_capacity(kin):
    tank = EnergyTankConfig(enabled=True, initial_J=0.06, floor_J=0.05, capacity_J=0.12)  # small: it must refuse
    cfg = dataclasses.replace(ControllerConfig(vaf=VafConfig(axis="goal", constraint_qp=False)), tank=tank)
    rig = Rig(kin, cfg)
    levels, refusals, masses = [], 0, []
    for k in range(1, 601):
        res = rig.step(turning_push(k))
        assert not res.diag.holding
        stages = res.diag.stages
        assert stages is not None
        assert tank.floor_J <= stages.tank_J <= tank.capacity_J
        assert stages.tank_refused_W >= 0.0 and stages.tank_refusals >= refusals
        assert math.isnan(stages.osc_index_N) and not stages.osc_tripped and stages.osc_trips == 0
        assert stages.d_add_Ns_per_m == 0.0
        levels.append(stages.tank_J)
        refusals = stages.tank_refusals
        masses.append(res.diag.law.m_xy_kg)
    assert max(masses) > min(masses) + 5.0  # the VAF's mass did vary (m = d / bandwidth)
    assert refusals > 0  # the small tank refused some of its increases
    assert max(levels) == pytest.approx(tank.capacity_J)  # and was refilled up to its capacity


def test_in_the_controller_the_tank_refuses_what_the_law_asks_when_empty(kin):
    # the oscillation adaptation raises the mass (m (d + d_add)/d) while moving; an empty, tiny tank cannot pay for it
    tank = EnergyTankConfig(enabled=True, initial_J=0.05, floor_J=0.05, capacity_J=0.0500001)
    cfg = dataclasses.replace(ControllerConfig.preset("IAF-L"), tank=tank, oscillation=OscillationConfig(enabled=True))
    rig = Rig(kin, cfg)
    for k in range(1, 700):
        t = k * T
        res = rig.step((4.0 * math.exp(1.0 * t) * math.sin(2.0 * math.pi * 3.0 * t), 10.0 * minimum_jerk(t / 0.5), 0.0))
        stages = res.diag.stages
        assert tank.floor_J <= stages.tank_J <= tank.capacity_J
        if stages.d_add_Ns_per_m > 0.0:
            break
    else:
        pytest.fail("the oscillation adaptation never acted")
    for _ in range(20):
        k += 1
        t = k * T
        res = rig.step((4.0 * math.exp(1.0 * t) * math.sin(2.0 * math.pi * 3.0 * t), 10.0, 0.0))
    stages, law = res.diag.stages, res.diag.law
    assert stages.tank_refusals > 0
    assert law.d_xy_Ns_per_m == pytest.approx(100.0 + stages.d_add_Ns_per_m)  # the damping is added
    assert law.m_xy_kg < 10.0 * law.d_xy_Ns_per_m / 100.0  # the mass it asked for was not all granted


def voluntary(k: int) -> tuple[float, float, float]:
    t = k * T
    return (-12.0 * minimum_jerk(t / 0.6), 15.0 * minimum_jerk(t / 0.8) - 20.0 * minimum_jerk((t - 1.2) / 0.8),
            6.0 * minimum_jerk((t - 0.4) / 1.0))


@pytest.mark.parametrize(
    "stages_cfg",
    [
        {},  # the same config
        {"tank": EnergyTankConfig(enabled=False, initial_J=0.05, floor_J=0.05, capacity_J=0.06),
         "oscillation": OscillationConfig(enabled=False, threshold_N=0.01, band_hz=0.1)},  # off, whatever their values
    ],
)
def test_with_both_stages_off_diagnostics_have_no_stages_and_the_commands_are_unchanged(kin, stages_cfg):
    base = ControllerConfig.preset("IAF-L")
    assert not base.tank.enabled and not base.oscillation.enabled  # off by default
    a, b = Rig(kin, base), Rig(kin, dataclasses.replace(base, **stages_cfg))
    for k in range(1, 501):
        ra, rb = a.step(voluntary(k)), b.step(voluntary(k))
        assert ra.diag.stages is None and rb.diag.stages is None
        np.testing.assert_array_equal(ra.command.q_ref_rad, rb.command.q_ref_rad)
        np.testing.assert_array_equal(ra.command.qd_ref_rad_s, rb.command.qd_ref_rad_s)
    assert np.linalg.norm(a.kin.compute(a.q).p_world_grip - a.kin.compute(kin.home_q_rad).p_world_grip) > 0.05


def test_a_tank_under_a_constant_law_changes_no_command(kin):
    # IAF-L never changes its mass: the tank never refuses, so the robot moves exactly as without it (both on the
    # reference code: the compiled period, which runs the tank-less one by default, rounds norms differently)
    base = dataclasses.replace(ControllerConfig.preset("IAF-L"), engine="reference")
    a, b = Rig(kin, base), Rig(kin, dataclasses.replace(base, tank=EnergyTankConfig(enabled=True)))
    for k in range(1, 501):
        ra, rb = a.step(voluntary(k)), b.step(voluntary(k))
        np.testing.assert_array_equal(ra.command.q_ref_rad, rb.command.q_ref_rad)
        assert rb.diag.stages.tank_refusals == 0
        assert 0.05 <= rb.diag.stages.tank_J <= 2.0
