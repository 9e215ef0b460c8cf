"""The simulator as a virtual IRC5: the MuJoCo plant in real time, speaking EGM to a PC-side controller.

The robot side of ABB Externally Guided Motion (controller/egm_guide.py is the PC side). `EgmLink` stands where
the controller stands in the one closed loop (sim/closed_loop.py), so a trial runs exactly as in process,
except that every period's measurement crosses UDP to the PC and the joint references come back:

1. real time: period k starts at t_wall0 + k T (sleep, then spin for the last 0.3 ms);
2. the period's FT sample goes to the PC's FT port (controller/ft_source.py datagram), then an `EgmRobot`
   message to its EGM port: header (sequence number k, time in ms), `feedBack` (measured joints in degrees, the
   simulation clock in `time`), `planned` (the reference being applied), motors on, RAPID running, and the
   handle's enabling switch in `RAPIDfromRobot.dnum[0]`;
3. it waits for the `EgmSensor` answer until the period's deadline (`reply_timeout_s`, default one period);
   the PC echoes k in `RAPIDtoRobot.dnum[0]`;
4. the plant applies the references with the servo model and delay of sim/plant.py.

Robot-side safety, as a real controller would:
- no valid reference by the deadline: the last accepted reference is held at zero speed (`missed`); after
  `stall_periods` consecutive misses the motion stops and the trial ends as the fault "no_reference";
- a reference step larger than `jump_tolerance` x the joint's speed limit x T (times the periods since the last
  accepted reference, which held) or a speed reference above `jump_tolerance` x the limit is refused, the motion
  stops and the trial ends as "reference_jump";
- an answer with a sequence number not above the last accepted one is ignored (`out_of_order`), one that
  echoes an earlier period is late (`late`, ignored), a datagram that does not parse or lacks six finite joints
  is `malformed` (ignored); none of them crashes the robot side.
With `realtime=False` nothing waits for the wall clock and each period waits up to `reply_timeout_s` for its
answer: a lockstep run whose trial can be compared with the in-process one exactly (tests).

Everything is on 127.0.0.1. The protobuf messages are abb-robot-client's definitions (extra `[robot]`).
"""

from __future__ import annotations

import math
import select
import socket
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from controller.ft_source import KIND_TARE, encode
from controller.types import Command
from sim.errors import SimConfigError, SimError, check
from sim.loop import PeriodRecord

LOCALHOST = "127.0.0.1"
_SPIN_S = 0.0003  # the last part of a wait is spent spinning: sleep overshoots by ~0.1 ms


def egm_messages() -> Any:
    """abb-robot-client's EGM protobuf module (SimError naming the extra if it is not installed)."""
    try:
        from abb_robot_client._egm_protobuf import egm_pb2
    except ImportError:
        raise SimError("the EGM messages need abb-robot-client: pip install 'vaf-testbed[robot]'") from None
    return egm_pb2


@dataclass(frozen=True)
class VirtualIrc5Config:
    egm_port: int = 6510  # the PC's EGM port (feedback goes there; answers come back to the robot's own port)
    ft_port: int = 6511  # the PC's FT stream port
    robot_port: int = 0  # the robot's own UDP port (0: any free one)
    stall_periods: int = 25  # consecutive periods without a valid reference that stop the motion (100 ms)
    jump_tolerance: float = 1.5  # refuse a reference step above this x the joint speed limit x T
    realtime: bool = True
    reply_timeout_s: float = 0.0  # how long a period waits for its answer (0: one period if realtime, else 1 s)

    def __post_init__(self) -> None:
        for name in ("egm_port", "ft_port"):
            check.integer_in(name, getattr(self, name), 1, 65535)
        check.integer_in("robot_port", self.robot_port, 0, 65535)
        check.integer_in("stall_periods", self.stall_periods, 1, 250_000)
        check.in_range("jump_tolerance", self.jump_tolerance, 1.0, 100.0)
        check.in_range("reply_timeout_s", self.reply_timeout_s, 0.0, 60.0, "s")
        if not isinstance(self.realtime, bool):
            raise SimConfigError(f"realtime={self.realtime!r} must be true or false")


class LinkReport(NamedTuple):
    """What the robot side saw of the EGM link."""

    periods: int  # periods run through the link
    sent: int  # EgmRobot messages sent
    received: int  # valid answers to their own period
    late: int  # answers to an earlier period (arrived after its deadline)
    missed: int  # periods without a valid answer by the deadline (the last reference held)
    malformed: int
    out_of_order: int
    refused: int  # references refused for a step beyond the joint speed limits
    stopped: str  # "" | "no_reference" | "reference_jump"
    ft_sent: int
    round_trip_us_median: float  # EgmRobot sent to its EgmSensor received [µs]
    round_trip_us_p99: float
    max_tracking_rad: float  # max over periods and joints of |q_ref - q| (the reference sent vs measured q)


class _Step(NamedTuple):
    command: Command


class EgmLink:
    """The controller's place in the closed loop, filled by a PC across EGM (module docstring)."""

    def __init__(self, cfg: VirtualIrc5Config, period_s: float, qd_max_rad_s: np.ndarray) -> None:
        self.cfg, self.T = cfg, period_s
        self._pb = egm_messages()
        from google.protobuf.message import DecodeError

        self._decode_error = DecodeError
        self._qd_max = cfg.jump_tolerance * np.asarray(qd_max_rad_s, float)  # what a reference may ask of a joint
        self._timeout = cfg.reply_timeout_s or (period_s if cfg.realtime else 1.0)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self.sock.bind((LOCALHOST, cfg.robot_port))
        except OSError as exc:
            self.sock.close()
            raise SimError(f"the virtual IRC5 cannot listen on UDP {LOCALHOST}:{cfg.robot_port}: {exc}") from None
        self.ft_sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.port = self.sock.getsockname()[1]
        self._egm_addr, self._ft_addr = (LOCALHOST, cfg.egm_port), (LOCALHOST, cfg.ft_port)
        self._n = dict(sent=0, received=0, late=0, missed=0, malformed=0, out_of_order=0, refused=0, ft_sent=0)
        self._rtt_us: list[float] = []
        self._tracking = 0.0
        self._k = 0
        self._last_sensor_seq = -1
        self._consecutive_missed = 0
        self._since_accepted = 0  # periods since the last accepted reference (its step may cover them all)
        self.stopped = ""
        self._q_ref: np.ndarray | None = None
        self._t_wall0: float | None = None

    # --- what ClosedLoop asks of a controller -------------------------------------------------------------

    def reset(self, q_rad: np.ndarray, goal_world: np.ndarray, t_s: float, fresh: bool = False) -> None:
        """The robot holds where it stands until the PC sends a reference (the PC resets its own controller)."""
        self._q_ref = np.array(q_rad, dtype=float)

    def tare(self, w_sensor: np.ndarray, q_rad: np.ndarray) -> None:
        """The hands-off reading goes to the PC's FT port (kind 'tare'): the PC tares with the same numbers."""
        self._send_ft(0.0, w_sensor, KIND_TARE)

    def step(self, meas: Any) -> _Step:
        """One period across the link; holds the last accepted reference when no valid answer comes."""
        if self._q_ref is None:
            raise SimError("EgmLink.step before reset")
        self._pace()
        k = self._k
        self._k += 1
        self._send_ft(meas.t_sample_s, meas.w_sensor)
        message = self._feedback(k, meas)
        t_sent = time.perf_counter()  # before the send: the PC may run first on a shared core
        self.sock.sendto(message, self._egm_addr)
        self._n["sent"] += 1
        answer = None if self.stopped else self._await(k, t_sent)
        self._since_accepted += 1
        if answer is None:
            qd = np.zeros(6)
            if not self.stopped:
                self._n["missed"] += 1
                self._consecutive_missed += 1
                if self._consecutive_missed >= self.cfg.stall_periods:
                    self.stopped = "no_reference"
        else:
            q_new, qd = answer
            self._consecutive_missed = 0
            # a reference may cover every period since the last accepted one (the held ones), no more
            if (np.any(np.abs(q_new - self._q_ref) > self._since_accepted * self.T * self._qd_max)
                    or np.any(np.abs(qd) > self._qd_max)):
                self._n["refused"] += 1
                self.stopped = "reference_jump"
                qd = np.zeros(6)
            else:
                self._q_ref = q_new
                self._since_accepted = 0
        self._tracking = max(self._tracking, float(np.max(np.abs(self._q_ref - np.asarray(meas.q_rad)))))
        return _Step(Command(self._q_ref.copy(), qd))

    def stop_reason(self) -> str:
        return self.stopped

    # --- the link ---------------------------------------------------------------------------------------------

    def _pace(self) -> None:
        if not self.cfg.realtime:
            return
        now = time.perf_counter()
        if self._t_wall0 is None:
            self._t_wall0 = now
        t_start = self._t_wall0 + self._k * self.T
        if t_start - now > _SPIN_S:
            time.sleep(t_start - now - _SPIN_S)
        while time.perf_counter() < t_start:
            pass

    def _send_ft(self, t_sample_s: float, w: np.ndarray, kind: int = 0) -> None:
        self.ft_sock.sendto(encode(self._n["ft_sent"], t_sample_s, w, kind), self._ft_addr)
        self._n["ft_sent"] += 1

    def _feedback(self, k: int, meas: Any) -> bytes:
        pb = self._pb
        m = pb.EgmRobot()
        m.header.seqno = k
        m.header.tm = int(1000.0 * meas.t_s) % 2**32
        m.header.mtype = pb.EgmHeader.MSGTYPE_DATA
        m.feedBack.joints.joints.extend(np.degrees(np.asarray(meas.q_rad, float)).tolist())
        sec = math.floor(meas.t_s)
        m.feedBack.time.sec = sec
        m.feedBack.time.usec = round(1e6 * (meas.t_s - sec))
        m.planned.joints.joints.extend(np.degrees(self._q_ref).tolist())
        m.motorState.state = pb.EgmMotorState.MOTORS_ON
        m.rapidExecState.state = pb.EgmRapidCtrlExecState.RAPID_RUNNING
        m.RAPIDfromRobot.dnum.append(1.0 if getattr(meas, "enabled", True) else 0.0)
        return m.SerializeToString()

    def _await(self, k: int, t_sent: float, timeout_s: float | None = None) -> tuple[np.ndarray, np.ndarray] | None:
        """The valid answer to period k, or None at the deadline (every other datagram counted and dropped)."""
        deadline = t_sent + (self._timeout if timeout_s is None else timeout_s)
        while True:
            wait = deadline - time.perf_counter()
            if wait <= 0.0 or not select.select([self.sock], [], [], wait)[0]:
                return None
            try:
                data = self.sock.recv(65536)
            except OSError:  # e.g. the PC's port closed (ICMP unreachable): no answer this time
                continue
            got = self._parse(data, k)
            if got is not None:
                self._rtt_us.append(1e6 * (time.perf_counter() - t_sent))
                self._n["received"] += 1
                return got

    def _parse(self, data: bytes, k: int) -> tuple[np.ndarray, np.ndarray] | None:
        m = self._pb.EgmSensor()
        try:
            m.ParseFromString(data)
        except self._decode_error:
            self._n["malformed"] += 1
            return None
        q, qd, echo = list(m.planned.joints.joints), list(m.speedRef.joints.joints), list(m.RAPIDtoRobot.dnum)
        if len(q) != 6 or not all(map(math.isfinite, q)) or (qd and (len(qd) != 6 or not all(map(math.isfinite, qd)))):
            self._n["malformed"] += 1
            return None
        if m.header.seqno <= self._last_sensor_seq:
            self._n["out_of_order"] += 1
            return None
        if not echo or echo[0] != k:
            self._n["late"] += 1
            self._last_sensor_seq = m.header.seqno
            return None
        self._last_sensor_seq = m.header.seqno
        return np.radians(q), np.radians(qd) if qd else np.zeros(6)

    def finish(self) -> None:
        """End the session: the answers still on their way are read for one more deadline (late), then one
        EgmRobot with RAPID stopped (the PC side ends too), then the sockets close."""
        pb = self._pb
        m = pb.EgmRobot()
        m.header.seqno = self._k
        m.header.mtype = pb.EgmHeader.MSGTYPE_DATA
        m.rapidExecState.state = pb.EgmRapidCtrlExecState.RAPID_STOPPED
        try:
            self._await(-1, time.perf_counter(), 2 * self.T)  # no period -1: what arrives is counted (late, ...)
            self.sock.sendto(m.SerializeToString(), self._egm_addr)
        finally:
            self.sock.close()
            self.ft_sock.close()

    def report(self) -> LinkReport:
        rtt = np.array(self._rtt_us) if self._rtt_us else np.array([math.nan])
        n = self._n
        return LinkReport(self._k, n["sent"], n["received"], n["late"], n["missed"], n["malformed"], n["out_of_order"],
                          n["refused"], self.stopped, n["ft_sent"], float(np.median(rtt)), float(np.percentile(rtt, 99)),
                          self._tracking)  # fmt: skip


class SessionLog:
    """Loop hook keeping what the trial's metrics need: time, grip position, the operator's force."""

    def __init__(self) -> None:
        self.t: list[float] = []
        self.p: list[np.ndarray] = []
        self.f: list[np.ndarray] = []

    def before_period(self, k: int, t_s: float) -> None:
        pass

    def after_period(self, rec: PeriodRecord) -> None:
        self.t.append(rec.t_s)
        self.p.append(rec.plant.p_world_grip)
        self.f.append(rec.operator.force_world_N if rec.operator is not None else np.zeros(3))

    def arrays(self, t0_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(t since the loop started (n,), grip positions (n, 3), hand forces (n, 3))."""
        if not self.t:
            return np.zeros(0), np.zeros((0, 3)), np.zeros((0, 3))
        return np.asarray(self.t) - t0_s, np.asarray(self.p), np.asarray(self.f)


class SessionResult(NamedTuple):
    outcome: Any  # sim.loop.LoopOutcome of the trial
    t_s: np.ndarray
    p_grip: np.ndarray
    f_hand: np.ndarray
    link: LinkReport
    session_s: float  # wall time of the whole session [s]


def run_session(spec: Any, cfg: VirtualIrc5Config, session_s: float = 0.0, hooks: Sequence[Any] = ()) -> SessionResult:
    """One trial of `spec` (sim.trial.TrialSpec) with its controller across EGM; then, if `session_s` is longer than
    the trial, hands-off periods (enabling switch released) until the session has lasted that long (simulated
    time, which is wall time when realtime). The PC side must be listening before this is called."""
    from controller.robot_limits import joint_limits
    from sim.loop import run
    from sim.trial import start_loop

    link = EgmLink(cfg, spec.sim.plant.period_s, joint_limits().qd_max_rad_s)
    wall0 = time.perf_counter()
    log = SessionLog()
    try:
        loop = start_loop(spec, link)
        outcome = run(loop, (log, *hooks), stop=link.stop_reason)
        remaining_s = session_s - loop.k * loop.plant.cfg.period_s
        if remaining_s > 0 and not link.stopped:
            loop.hands_off_check(remaining_s)
    finally:
        link.finish()
    t, p, f = log.arrays(loop.t0_s)
    return SessionResult(outcome, t, p, f, link.report(), time.perf_counter() - wall0)
