"""The PC side of ABB Externally Guided Motion (EGM): the admittance controller against a robot controller.

EGM (ABB Application manual "Externally Guided Motion", RobotWare 6) streams UDP at up to 250 Hz, the thesis's
4 ms period. The robot controller sends `EgmRobot` (measured joints in degrees, its clock, its state) to the
PC's port; the PC answers each with `EgmSensor` (joint references in degrees, speed references in deg/s).
The protobuf messages are handled by `abb-robot-client` (its `egm.EGM`; extra `[robot]`); this module turns
them into the controller's `Measurement` and its `Command` back:

- the measured joints come from `feedBack.joints`, the period's time from `feedBack.time` (the robot's clock:
  the controller's CLOCK check runs on it), the joint speeds by differencing the joints (EGM feedback carries no
  speeds; the controller uses them only for its joint-speed range check);
- the force from an `FtSource` (controller/ft_source.py): the newest sample taken at or before the message's time
  (the FT stream's time stamps must be on the robot's clock: the virtual IRC5's are; a real sensor's source must
  map its own clock onto the robot's); a later sample waits for a later message;
- the handle's enabling switch from `RAPIDfromRobot.dnum[0]` (1 held, 0 released; absent: held);
- every reply echoes the robot's sequence number in `RAPIDtoRobot.dnum[0]`, so the robot side can tell a reply
  to this period from a late one.

Start: the first EGM message starts the task. The controller is reset at the measured joints and tared with
the robot side's hands-off reading (an `FtSource` tare datagram) if one came, else with the mean of the last
`tare_s` of samples that arrived before the first EGM message (the operator's hands must be off the handle
until the robot is under EGM). End: `rapidExecState` RAPID_STOPPED (the robot side ended the session), no
message for `idle_timeout_s`, or `stop()` returning True.

Robustness: a datagram that does not parse, lacks six finite joints, or whose sequence number is not above the
last one is counted (`malformed`, `out_of_order`) and not answered; nothing the network delivers raises. After a
hiccup only the newest queued message is answered (the older ones are `stale`). 25 out-of-order messages in a row
mean the robot restarted EGM: the session ends ("sequence_reset"; start `vaf guide` again). The idle timer runs
from the last accepted message.
"""

from __future__ import annotations

import math
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from controller.errors import ConfigError, ControllerError, check
from controller.ft_source import KIND_TARE, FtSource
from controller.types import Measurement, fault_names

ROBOT_EXTRA = "pip install 'vaf-testbed[robot]' (abb-robot-client)"
EGM_CLOCK_RESOLUTION_S = 1e-6  # EgmClock counts microseconds
SEQUENCE_RESET_MESSAGES = 25  # this many out-of-order messages in a row: the robot restarted EGM (100 ms)


class GuideError(ControllerError):
    """The EGM session could not run (no client library, no robot, no force readings)."""


@dataclass(frozen=True)
class GuideConfig:
    egm_port: int = 6510  # the PC's UDP port, as configured in the robot controller's UdpUc device (0: any free)
    host: str = "127.0.0.1"  # the PC's address to listen on (a real robot: its interface on the robot network)
    goal_world_m: tuple[float, float, float] = (0.10, 0.50, 0.45)  # the VAF's goal [m]
    first_message_timeout_s: float = 30.0  # waiting for the robot to start EGM [s]
    idle_timeout_s: float = 0.5  # after the start: no message for this long ends the session [s]
    tare_s: float = 0.1  # self-tare window: the samples of this long before the first EGM message [s]

    def __post_init__(self) -> None:
        check.integer_in("egm_port", self.egm_port, 0, 65535)
        object.__setattr__(self, "goal_world_m", check.vector("goal_world_m", self.goal_world_m, 3, "m"))
        if not isinstance(self.host, str) or not self.host:
            raise ConfigError(f"host={self.host!r} must be an IPv4 address to listen on, e.g. 127.0.0.1")
        for name in ("first_message_timeout_s", "idle_timeout_s", "tare_s"):
            check.positive(name, getattr(self, name), "s")


class GuideReport(NamedTuple):
    """What the PC side saw of one session."""

    end: str  # "robot_stopped" | "idle" | "no_robot" | "stopped" | "sequence_reset" (the robot restarted EGM)
    periods: int  # EGM messages answered
    received: int  # EgmRobot datagrams that parsed, answered or not (not the final RAPID-stopped one)
    sent: int
    malformed: int
    out_of_order: int
    stale: int  # older messages of a backlog (after a hiccup), dropped unanswered: only the newest is answered
    ft_received: int
    ft_malformed: int
    tare: str  # "robot" (the robot side's hands-off reading) | "stream" (own mean) | "" (never started)
    holding_periods: int  # periods the controller held (a fault, or the enabling switch released)
    first_fault: str  # the controller's first fault names ('' if none)
    step_us_median: float  # message parsed to reply ready (measurement, controller step, reply), per period [µs]
    step_us_p99: float


def egm_client(port: int, host: str = "127.0.0.1") -> Any:
    """abb-robot-client's EGM endpoint listening on host:port (0: any free port; GuideError naming the extra if the
    client is not installed). The client binds every interface; its socket is rebound to `host` (a real robot:
    the address of the PC's interface on the robot network, or 0.0.0.0)."""
    import socket

    try:
        from abb_robot_client.egm import EGM
    except ImportError:
        raise GuideError(f"the EGM client is not installed: {ROBOT_EXTRA}") from None
    egm = EGM(0)  # bound to any free port on every interface; moved to host:port below
    egm.socket.close()
    egm.socket = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        egm.socket.bind((host, port))
    except (OSError, OverflowError) as exc:
        egm.socket.close()
        raise GuideError(f"cannot listen for EGM on UDP {host}:{port}: {exc}") from None
    return egm


class EgmGuide:
    """One EGM session of `controller` (an AdmittanceController) against the robot at the far end of `egm_port`."""

    def __init__(self, controller: Any, cfg: GuideConfig, ft: FtSource, egm: Any | None = None) -> None:
        self.controller, self.cfg, self.ft = controller, cfg, ft
        self.egm = egm if egm is not None else egm_client(cfg.egm_port, cfg.host)
        from google.protobuf.message import DecodeError

        self._decode_error = DecodeError
        T = controller.config.period_s
        self._recent: deque[Any] = deque(maxlen=max(1, round(cfg.tare_s / T)))  # samples for a self-tare

    @property
    def egm_port(self) -> int:
        """The UDP port the PC side listens on (the one chosen when configured with 0)."""
        return int(self.egm.socket.getsockname()[1])

    def serve(self, stop: Callable[[], bool] | None = None, ready: Callable[[], None] | None = None) -> GuideReport:
        """Answer EGM messages until the session ends (module docstring). `ready` is called once listening."""
        try:
            return self._serve(stop, ready)
        finally:
            self.egm.socket.close()

    def _receive_newest(self, n: dict[str, int]) -> Any:
        """The newest usable EgmRobot (waiting up to 50 ms for the first), the older queued ones counted as stale and
        dropped: after a hiccup the PC answers the robot's present, not its past. A datagram that does not parse or
        lacks six finite joints and a time (`malformed`), or that is not newer than the newest so far, never
        displaces a usable one."""
        newest, newest_addr = None, None
        timeout = 0.05
        while True:
            try:
                ok, state = self.egm.receive_from_robot(timeout=timeout)
            except self._decode_error:
                n["malformed"] += 1
                timeout = 0.0
                continue
            timeout = 0.0
            if not ok:
                # the client answers whoever sent the last datagram it read: make that the newest usable one's sender
                self.egm.egm_addr = newest_addr
                return newest
            msg = state.robot_message
            if msg.HasField("rapidExecState") and msg.rapidExecState.state == msg.rapidExecState.RAPID_STOPPED:
                return state  # the session's end overrides any backlog
            n["received"] += 1
            q_deg = state.joint_angles
            if q_deg is None or len(q_deg) != 6 or not np.all(np.isfinite(q_deg)) or not msg.feedBack.HasField("time"):
                n["malformed"] += 1
                continue
            if newest is not None:
                if msg.header.seqno <= newest.robot_message.header.seqno:
                    n["out_of_order"] += 1
                    continue
                n["stale"] += 1
            newest, newest_addr = state, self.egm.egm_addr

    def _take_ft(self, t_s: float) -> None:
        """Move the FT samples taken at or before t_s (the robot's clock) from the stream into use; later ones wait
        for a later message."""
        self._pending.extend(self.ft.drain())
        t_s += EGM_CLOCK_RESOLUTION_S  # the message's time is rounded to the EGM clock's microsecond
        while self._pending and self._pending[0].t_sample_s <= t_s:
            s = self._pending.popleft()
            if s.kind == KIND_TARE:
                self._tare_reading = s
            else:
                self._sample = s
                self._recent.append(s)

    def _serve(self, stop: Callable[[], bool] | None, ready: Callable[[], None] | None) -> GuideReport:
        cfg, ctrl = self.cfg, self.controller
        n = dict(received=0, sent=0, malformed=0, out_of_order=0, stale=0, holding=0)
        step_us: list[float] = []
        started, tare, first_fault, end = False, "", "", ""
        last_seq, q_prev, t_prev = -1, None, math.nan
        consecutive_out_of_order = 0
        self._pending: deque[Any] = deque()
        self._tare_reading = self._sample = None
        t_last_msg = time.monotonic()
        if ready is not None:
            ready()
        while not end:
            if stop is not None and stop():
                end = "stopped"
                break
            state = self._receive_newest(n)
            t0 = time.perf_counter()
            now = time.monotonic()
            if state is None:
                if not started:  # keep the stream flowing (the socket buffer would keep only its oldest ~1 s)
                    self._take_ft(math.inf)
                limit = cfg.idle_timeout_s if started else cfg.first_message_timeout_s
                if now - t_last_msg > limit:
                    end = "idle" if started else "no_robot"
                continue
            msg = state.robot_message
            if msg.HasField("rapidExecState") and msg.rapidExecState.state == msg.rapidExecState.RAPID_STOPPED:
                end = "robot_stopped"
                break
            q_deg = state.joint_angles
            seq = msg.header.seqno
            if seq <= last_seq:
                n["out_of_order"] += 1
                consecutive_out_of_order += 1
                if consecutive_out_of_order >= SEQUENCE_RESET_MESSAGES:  # the robot restarted EGM: a new session
                    end = "sequence_reset"
                continue
            consecutive_out_of_order = 0
            last_seq = seq
            t_last_msg = now
            q = np.radians(np.asarray(q_deg, dtype=float))
            t = msg.feedBack.time.sec + 1e-6 * msg.feedBack.time.usec
            self._take_ft(t)
            if not started:
                if self._tare_reading is not None:
                    w_tare, tare = self._tare_reading.w_sensor, "robot"
                elif self._recent:
                    w_tare, tare = np.mean([s.w_sensor for s in self._recent], axis=0), "stream"
                else:
                    raise GuideError("no force/torque sample arrived before the first EGM message: start the FT "
                                     "stream (hands off the handle) before the robot starts EGM")
                ctrl.reset(q, np.array(cfg.goal_world_m), t, fresh=True)
                ctrl.tare(w_tare, q)
                started = True
            qd = (q - q_prev) / (t - t_prev) if q_prev is not None and t > t_prev else np.zeros(6)
            q_prev, t_prev = q, t
            rapid = state.rapid_from_robot
            enabled = bool(rapid[0] > 0.5) if rapid is not None and len(rapid) else True
            sample = self._sample
            w, t_sample = (sample.w_sensor, sample.t_sample_s) if sample is not None else (np.full(6, np.nan), t)
            res = ctrl.step(Measurement(t, w, t_sample, q, qd, enabled))
            d = res.diag
            if d.holding:
                n["holding"] += 1
            if d.faults and not first_fault:
                first_fault = fault_names(d.faults)
            cmd = res.command
            q_ref_deg, qd_ref_deg = np.degrees(cmd.q_ref_rad), np.degrees(cmd.qd_ref_rad_s)
            step_us.append(1e6 * (time.perf_counter() - t0))  # measurement, controller step, reply: before the send
            if self.egm.send_to_robot(q_ref_deg, qd_ref_deg, rapid_to_robot=[float(seq)]):
                n["sent"] += 1
        us = np.array(step_us) if step_us else np.array([math.nan])
        ft = self.ft
        return GuideReport(end, len(step_us), n["received"], n["sent"], n["malformed"], n["out_of_order"], n["stale"],
                           getattr(ft, "received", 0), getattr(ft, "malformed", 0), tare, n["holding"], first_fault,
                           float(np.median(us)), float(np.percentile(us, 99)))  # fmt: skip
