"""Robotiq FT300 model on top of MuJoCo's ideal force/torque sensor.

MuJoCo gives the exact interaction wrench, as the force the parent exerts on the sensor body, in the
`ft_sensor` site frame, and ignores the `noise` attribute. A real FT300 reports the wrench applied to its
tool side, at 100 Hz, with noise (~0.1 N), a resolution of 0.01 N / 0.001 N·m and a bias. This class adds
exactly that, in code: sign flip, bias, Gaussian noise, quantisation, sample-and-hold.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from sim.errors import check


@dataclass(frozen=True)
class FtSensorConfig:
    """FT300 datasheet values (Robotiq FT300 specifications); bias is a per-trial random offset."""

    rate_Hz: float = 100.0
    force_noise_N: float = 0.1
    torque_noise_Nm: float = 0.005
    force_resolution_N: float = 0.01
    torque_resolution_Nm: float = 0.001
    bias_force_N: float = 2.0  # std of the random per-trial offset, removed by the controller's tare
    bias_torque_Nm: float = 0.05

    def __post_init__(self) -> None:
        for name in ("rate_Hz", "force_resolution_N", "torque_resolution_Nm"):
            check.positive(f"ft_sensor.{name}", getattr(self, name))
        for name in ("force_noise_N", "torque_noise_Nm", "bias_force_N", "bias_torque_Nm"):
            check.non_negative(f"ft_sensor.{name}", getattr(self, name))


class FtSensor:
    """Sampled, noisy, quantised FT300 reading of the MuJoCo sensors `ft_force` and `ft_torque`."""

    def __init__(self, model: mujoco.MjModel, cfg: FtSensorConfig, rng: np.random.Generator) -> None:
        self._cfg = cfg
        self._rng = rng
        adr_f, adr_t = int(model.sensor("ft_force").adr[0]), int(model.sensor("ft_torque").adr[0])
        # [F; T] in sensordata: a slice when the torque follows the force (as in scene.xml; indexing then reads a
        # view, no gather), else the six indices
        self._channels = slice(adr_f, adr_f + 6) if adr_t == adr_f + 3 else np.r_[adr_f : adr_f + 3, adr_t : adr_t + 3]
        self._period_s = 1.0 / cfg.rate_Hz
        self._bias = np.concatenate([rng.normal(0, cfg.bias_force_N, 3), rng.normal(0, cfg.bias_torque_Nm, 3)])
        self._noise_std = np.array([cfg.force_noise_N] * 3 + [cfg.torque_noise_Nm] * 3)
        self._resolution = np.array([cfg.force_resolution_N] * 3 + [cfg.torque_resolution_Nm] * 3)
        # (held sample, its time stamp): what `read` returns until the next sample, built once per sample
        self._reading: tuple[np.ndarray, float] = (np.zeros(6), -np.inf)
        self._n_last = -1  # index of the last sample on the sensor's own clock (k / rate_Hz)

    def read(self, data: mujoco.MjData, t_s: float) -> tuple[np.ndarray, float]:
        """(w_sensor (6,) [N, N·m] in the sensor frame, time stamp of that sample [s]).

        The sensor samples on its own 100 Hz grid; a read returns the newest sample taken by then (the
        sample is taken at the first read after its grid time, so the controller sees it at most one
        control period late). The wrench is MuJoCo's from the last physics step (about 1 ms old)."""
        n = math.floor(t_s / self._period_s + 1e-6)
        if n > self._n_last:
            self._n_last = n
            # The same operations, in the same order, as round((-[F; T] + bias) + noise * std, resolution): np.rint
            # is what np.round does at 0 decimals, and the in-place operators give the same bits as the binary ones
            # without a temporary array each. `w` itself is new every sample: the controller and the logs keep it.
            w = -data.sensordata[self._channels]
            w += self._bias
            noise = self._rng.normal(0.0, 1.0, 6)
            noise *= self._noise_std
            w += noise
            w /= self._resolution
            np.rint(w, out=w)
            w *= self._resolution
            self._reading = (w, t_s)
        return self._reading
