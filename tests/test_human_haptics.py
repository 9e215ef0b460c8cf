"""Haptic layer parts: felt resistance, the extremum seeker's gradient estimate, the arrival feeling."""

import math

import numpy as np
import pytest

from human_model.haptics import (
    ARRIVAL_DWELL_S,
    ARRIVAL_MIN_TRAVEL_M,
    STEADY_HOLD_S,
    ArrivalFeeler,
    ExtremumSeeker,
    FeltResistance,
    SteadyPace,
)

DT = 0.004


def test_felt_resistance_converges_to_force_over_speed_and_ignores_rest() -> None:
    felt = FeltResistance(150.0)
    assert felt.update(DT, (10.0, 0.0, 0.0), (0.0, 0.001, 0.0)) is None  # too slow to feel anything
    assert felt.value_Ns_per_m == pytest.approx(150.0)
    for _ in range(1000):
        log_r = felt.update(DT, (30.0, 40.0, 0.0), (0.0, 0.0, 0.2))
    assert log_r == pytest.approx(math.log(250.0))
    assert felt.value_Ns_per_m == pytest.approx(250.0, rel=1e-4)


@pytest.mark.parametrize("slope", [-1.2, -0.3, 0.5, 1.0])
def test_seeker_estimates_the_slope_of_ln_resistance_against_the_dither(slope: float) -> None:
    seeker = ExtremumSeeker(amp_rad=0.08, freq_Hz=1.0, phase_rad=0.3)
    rng = np.random.default_rng(0)
    estimates = []
    for k in range(int(30.0 / DT)):
        dither = seeker.dither_rad(k * DT)
        log_r = math.log(200.0) + slope * dither + 0.002 * rng.standard_normal()
        estimates.append(seeker.update(DT, log_r, dither, steady=True))
    assert np.mean(estimates[len(estimates) // 2:]) == pytest.approx(slope, rel=0.1, abs=0.02)


def test_seeker_sees_no_gradient_when_resistance_does_not_depend_on_direction() -> None:
    seeker = ExtremumSeeker(amp_rad=0.08, freq_Hz=1.0, phase_rad=0.0)
    rng = np.random.default_rng(1)
    estimates = [seeker.update(DT, math.log(200.0) + 0.05 * rng.standard_normal(), seeker.dither_rad(k * DT), True)
                 for k in range(int(60.0 / DT))]
    assert abs(np.mean(estimates)) < 0.05


def test_seeker_ignores_unsteady_samples() -> None:
    seeker = ExtremumSeeker(amp_rad=0.08, freq_Hz=1.0, phase_rad=0.0)
    for k in range(2000):  # a ramp of resistance that happens to coincide with the dither: not listened to
        seeker.update(DT, 5.0 + 3.0 * seeker.dither_rad(k * DT), seeker.dither_rad(k * DT), steady=False)
    assert seeker.gradient == 0.0


def test_steady_pace_needs_a_steady_planned_speed_for_the_hold_time() -> None:
    steady = SteadyPace()
    ramp = [steady.update(DT, 0.01 + 0.5 * k * DT) for k in range(200)]  # speeding up fast
    assert not any(ramp)
    flat = [steady.update(DT, 0.1) for _ in range(int(2 * STEADY_HOLD_S / DT))]
    first = flat.index(True)
    assert first * DT >= STEADY_HOLD_S - DT and all(flat[first:])


def test_arrival_needs_travel_a_rise_over_the_easiest_and_the_dwell() -> None:
    feeler, n = ArrivalFeeler(ratio=2.0), int(ARRIVAL_DWELL_S / DT)
    assert not any(feeler.update(DT, math.log(900.0), ARRIVAL_MIN_TRAVEL_M / 2, True) for _ in range(2 * n))
    assert not any(feeler.update(DT, math.log(100.0), 0.5, True) for _ in range(n))  # easiest felt: 100
    assert not any(feeler.update(DT, math.log(190.0), 0.5, True) for _ in range(2 * n))  # below the ratio
    assert not any(feeler.update(DT, math.log(300.0), 0.5, False) for _ in range(2 * n))  # not searching
    results = [feeler.update(DT, math.log(300.0), 0.5, True) for _ in range(n + 1)]
    assert results[-1] and not any(results[:-2])
