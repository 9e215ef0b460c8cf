"""The grip speed cap on the simulated robot: constant pushes from home drive the arm to full reach, where the
joint references once forced grip speeds of 0.56-0.97 m/s (measured in MuJoCo). Measured and commanded speed
must stay within 0.25 m/s over the whole trial."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import pytest

from controller.config import ControllerConfig
from controller.controller import AdmittanceController
from sim.ft_sensor import FtSensor
from sim.loop import run_loop
from sim.plant import Plant
from sim.closed_loop import hands_off_tare
from sim.trial import SimConfig, _kinematics

CAP_M_S = 0.25


class _Intent(NamedTuple):
    p_world_intended: np.ndarray


class _Out(NamedTuple):
    force_world_N: np.ndarray
    released: bool
    diag: _Intent


class ConstantPush:
    """An operator that pushes the grip with a constant world force and never lets go."""

    def __init__(self, f_world_N) -> None:
        self.f = np.asarray(f_world_N, float)

    def step(self, t_s, p_world_grip, v_world_grip) -> _Out:
        return _Out(self.f, False, _Intent(p_world_grip))


class SpeedLog:
    def __init__(self) -> None:
        self.v_meas: list[float] = []
        self.q_ref: list[np.ndarray] = []

    def before_period(self, k, t_s) -> None:
        pass

    def after_period(self, rec) -> None:
        self.v_meas.append(float(np.linalg.norm(rec.plant.v_world_grip)))
        self.q_ref.append(rec.step.command.q_ref_rad.copy())


@pytest.mark.parametrize(("preset", "f"), [("IAF-L", (30.0, 0, 0)), ("IAF-L", (0, -40.0, 0)), ("VAF", (60.0, 0, 0))])
def test_constant_push_from_home_stays_under_the_cap(preset, f):
    kin = _kinematics()
    plant = Plant()
    q0 = kin.home_q_rad
    plant.reset(q0)
    sensor = FtSensor(plant.model, SimConfig().ft_sensor, np.random.default_rng(0))
    ctl = AdmittanceController(ControllerConfig.preset(preset), kin)
    w_tare = hands_off_tare(plant, sensor, q0, 0.1)
    state = plant.state()
    ctl.reset(state.q_rad, np.array([0.1, 0.5, 0.45]), plant.data.time, fresh=True)
    ctl.tare(w_tare, state.q_rad)
    log = SpeedLog()
    outcome = run_loop(plant, sensor, ctl, ConstantPush(f), 5.0, (log,))
    assert outcome.end == "timeout" and outcome.periods > 1000  # pushed for the whole time, no fault
    p = np.array([kin.grip_position(q) for q in [state.q_rad, *log.q_ref]])
    v_cmd = np.linalg.norm(np.diff(p, axis=0), axis=1) / 0.004
    assert v_cmd.max() <= CAP_M_S + 1e-9
    assert max(log.v_meas) <= CAP_M_S
    assert max(log.v_meas) > 0.2  # it did reach the cap: the test pushes hard enough
    assert np.linalg.norm(p[-1] - p[0]) > 0.15  # and travelled to the edge of the workspace
