"""EGM on localhost: the FT stream's datagrams, the PC side (controller/egm_guide.py) against the virtual IRC5
(sim/virtual_irc5.py): lockstep equality with the in-process trial, a 10 s real-time round trip without loss,
a stalled or lossy PC side stopping the robot, refused reference jumps, and malformed datagrams on every port."""

from __future__ import annotations

import math
import os
import signal
import socket
import struct
import threading
import time

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

pytest.importorskip("abb_robot_client")

from abb_robot_client._egm_protobuf import egm_pb2  # noqa: E402
from abb_robot_client.egm import EGM  # noqa: E402

from controller.config import ControllerConfig, ConfigError  # noqa: E402
from controller.egm_guide import EgmGuide, GuideConfig, GuideError, egm_client  # noqa: E402
from controller.ft_source import FT_DATAGRAM, KIND_TARE, UdpFtSource, decode, encode  # noqa: E402
from experiments.egm_demo.demo import compare_metrics, demo_spec, lost_packets, pc_report, start_pc, stop  # noqa: E402
from experiments.known_goal.metrics import MetricsConfig, compute_metrics  # noqa: E402
from sim.errors import SimConfigError  # noqa: E402
from sim.trial import run_trial  # noqa: E402
from sim.virtual_irc5 import VirtualIrc5Config, run_session  # noqa: E402

GOAL = (0.10, 0.50, 0.45)


def metrics(t, p, f, outcome):
    return compute_metrics(t, p, f, outcome.t_end_s, outcome.end, GOAL[:2], MetricsConfig())


@pytest.fixture(scope="module")
def kinematics():
    from controller.kinematics import Kinematics

    return Kinematics()


class ThreadedPc:
    """The PC side in a thread of this process (for lockstep runs; real-time runs use its own process)."""

    def __init__(self, kinematics, technique="VAF"):
        from controller.controller import AdmittanceController

        self.ft = UdpFtSource(0)
        self.guide = EgmGuide(AdmittanceController(ControllerConfig.preset(technique), kinematics),
                              GuideConfig(egm_port=0, goal_world_m=GOAL, idle_timeout_s=2.0), self.ft)
        self.report = None
        self.thread = threading.Thread(target=self._serve, daemon=True)
        self.thread.start()

    def _serve(self):
        self.report = self.guide.serve()

    def config(self, **kw):
        return VirtualIrc5Config(egm_port=self.guide.egm_port, ft_port=self.ft.port, **kw)

    def join(self):
        self.thread.join(timeout=10)
        self.ft.close()
        return self.report


# --- the FT stream's datagrams --------------------------------------------------------------------------------


@given(seq=st.integers(0, 2**64 - 1), t=st.floats(-1e9, 1e9), w=st.lists(st.floats(-1e6, 1e6), min_size=6, max_size=6),
       kind=st.sampled_from([0, KIND_TARE]))
@settings(max_examples=50, deadline=None)
def test_ft_datagram_round_trip(seq, t, w, kind):
    s = decode(encode(seq, t, np.array(w), kind))
    assert s is not None and (s.seq, s.t_sample_s, s.kind) == (seq, t, kind) and s.w_sensor.tolist() == w


@given(data=st.binary(max_size=200))
@settings(max_examples=200, deadline=None)
def test_random_bytes_never_decode_into_a_sample_unless_well_formed(data):
    s = decode(data)
    if s is not None:  # only a 72-byte datagram with the magic, a known kind and finite values
        assert len(data) == FT_DATAGRAM.size and data[:4] == b"VFT1" and np.all(np.isfinite(s.w_sensor))


def test_ft_source_counts_malformed_and_out_of_order_datagrams():
    src = UdpFtSource(0)
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    addr = ("127.0.0.1", src.port)
    good = [encode(i, 0.01 * i, np.full(6, float(i))) for i in (1, 2, 5)]
    bad = [b"", b"x" * 72, encode(3, math.nan, np.zeros(6)), FT_DATAGRAM.pack(b"VFT1", 7, 9, 0.0, *[0.0] * 6), good[0][:-1]]
    for d in (good[0], *bad, good[1], good[0], good[2]):  # good[0] again: out of order
        tx.sendto(d, addr)
    time.sleep(0.05)
    got = src.drain()
    assert [s.seq for s in got] == [1, 2, 5]
    assert (src.malformed, src.out_of_order, src.received) == (5, 1, 3)
    assert src.drain() == []
    tx.close()
    src.close()


# --- configuration ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("kw, key", [({"egm_port": 70000}, "egm_port"), ({"goal_world_m": (0.0, 1.0)}, "goal_world_m"),
                                     ({"idle_timeout_s": 0.0}, "idle_timeout_s"), ({"host": ""}, "host")])
def test_guide_config_names_the_bad_key(kw, key):
    with pytest.raises(ConfigError, match=key):
        GuideConfig(**kw)


@pytest.mark.parametrize("kw, key", [({"egm_port": 0}, "egm_port"), ({"stall_periods": 0}, "stall_periods"),
                                     ({"jump_tolerance": 0.5}, "jump_tolerance"), ({"realtime": 1}, "realtime")])
def test_virtual_irc5_config_names_the_bad_key(kw, key):
    with pytest.raises(SimConfigError, match=key):
        VirtualIrc5Config(**kw)


def test_the_egm_client_listens_on_localhost_only_and_reports_a_taken_port():
    egm = egm_client(0)
    host, port = egm.socket.getsockname()
    assert host == "127.0.0.1" and port > 0
    with pytest.raises(GuideError, match=str(port)):
        egm_client(port)
    egm.socket.close()


# --- the two sides together --------------------------------------------------------------------------------------


def test_a_lockstep_egm_trial_equals_the_in_process_trial(kinematics):
    """Without the wall clock every period waits for its answer: the only differences are EGM's degrees and
    microseconds, so the trial is the in-process one to rounding."""
    spec = demo_spec("VAF", 0, None, 12.0)
    pc = ThreadedPc(kinematics)
    session = run_session(spec, pc.config(realtime=False))
    report = pc.join()
    ref = run_trial(spec)
    assert session.outcome.end == ref.outcome.end and session.outcome.t_end_s == ref.outcome.t_end_s
    link = session.link
    assert link.sent == link.received == report.received == report.periods == link.periods
    assert (link.late, link.missed, link.malformed, link.refused, link.stopped) == (0, 0, 0, 0, "")
    assert report.tare == "robot" and report.end == "robot_stopped" and report.malformed == 0
    n = len(ref.log.t_s)
    np.testing.assert_allclose(session.p_grip[:n], ref.log.p_grip, rtol=0, atol=1e-9)
    for check in compare_metrics(metrics(session.t_s, session.p_grip, session.f_hand, session.outcome),
                                 metrics(ref.log.t_s, ref.log.p_grip, ref.log.f_hand, ref.outcome)):
        assert check.difference == pytest.approx(0.0, abs=1e-9 * max(1.0, abs(check.in_process))), check


def test_ten_seconds_at_250_hz_lose_no_packet(tmp_path):
    """The PC side in its own process, the virtual IRC5 in real time: every message of 10 s gets its answer."""
    spec = demo_spec("VAF", 0, None, 10.0)
    proc, egm_port, ft_port = start_pc(spec.controller, GOAL, str(tmp_path))
    try:
        session = run_session(spec, VirtualIrc5Config(egm_port=egm_port, ft_port=ft_port), session_s=10.0)
        pc = pc_report(proc)
    finally:
        stop(proc)
    link = session.link
    assert link.periods == 2500 and 9.9 < session.session_s < 11.0
    assert lost_packets(link, pc) == 0 and pc["malformed"] == link.malformed == 0
    # late answers: a shared 2-core machine, the suite's other worker busy beside it, is late now and then (55 of 2500
    # seen once); a link that lost its pace would miss most. Every message still gets its answer (lost == 0 above)
    assert link.stopped == "" and link.missed <= 125
    assert 0 < link.round_trip_us_median < 4000 and pc["end"] == "robot_stopped"


def test_a_stalled_pc_side_stops_the_robot(tmp_path):
    spec = demo_spec("VAF", 0, None, 10.0)
    proc, egm_port, ft_port = start_pc(spec.controller, GOAL, str(tmp_path))
    timer = threading.Timer(1.5, os.kill, (proc.pid, signal.SIGSTOP))
    try:
        timer.start()
        session = run_session(spec, VirtualIrc5Config(egm_port=egm_port, ft_port=ft_port, stall_periods=10), session_s=10.0)
    finally:
        timer.cancel()
        os.kill(proc.pid, signal.SIGCONT)
        stop(proc)
    link = session.link
    assert link.stopped == "no_reference" and session.outcome.end == "fault" and session.outcome.fault == "no_reference"
    assert link.missed >= 10 and 1.3 < session.outcome.t_end_s < 3.0  # detected within the stall periods
    speed = np.linalg.norm(np.diff(session.p_grip[-30:], axis=0), axis=1) / 0.004
    assert speed[-1] < 0.01  # the robot holds its last reference [m/s]


class FakePc:
    """An EGM peer on abb-robot-client's own endpoint that answers as `reply(k, q_deg)` says (None: stay silent)."""

    def __init__(self, reply):
        self.egm = EGM(0)
        self.port = self.egm.socket.getsockname()[1]
        self.ft = UdpFtSource(0)
        self.reply, self.done = reply, False
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self):
        while not self.done:
            ok, state = self.egm.receive_from_robot(timeout=0.05)
            if not ok or state.joint_angles is None:
                continue
            k = state.robot_message.header.seqno
            q = self.reply(k, np.asarray(state.robot_message.planned.joints.joints))
            if q is not None:
                self.egm.send_to_robot(q, np.zeros(6), rapid_to_robot=[float(k)])

    def close(self):
        self.done = True
        self.thread.join(timeout=5)
        self.egm.socket.close()
        self.ft.close()


def test_isolated_packet_loss_holds_the_reference_and_sustained_loss_stops():
    spec = demo_spec("IAF-L", 0, None, 3.0)
    lossy = FakePc(lambda k, q: None if k % 5 == 4 else q)  # every fifth answer lost
    try:
        s = run_session(spec, VirtualIrc5Config(egm_port=lossy.port, ft_port=lossy.ft.port, realtime=False,
                                                reply_timeout_s=0.05))
    finally:
        lossy.close()
    assert s.link.stopped == "" and s.link.missed == pytest.approx(s.link.periods / 5, abs=2)
    silent_after = FakePc(lambda k, q: q if k < 100 else None)
    try:
        s = run_session(spec, VirtualIrc5Config(egm_port=silent_after.port, ft_port=silent_after.ft.port, realtime=False,
                                                reply_timeout_s=0.02, stall_periods=25))
    finally:
        silent_after.close()
    assert s.link.stopped == "no_reference" and s.outcome.fault == "no_reference" and s.link.periods == 125


def test_a_reference_jump_beyond_the_joint_speed_limits_is_refused():
    spec = demo_spec("IAF-L", 0, None, 3.0)
    jumper = FakePc(lambda k, q: q + (5.0 if k == 50 else 0.0))  # 5 degrees in 4 ms on every joint at period 50
    try:
        s = run_session(spec, VirtualIrc5Config(egm_port=jumper.port, ft_port=jumper.ft.port, realtime=False,
                                                reply_timeout_s=0.05))
    finally:
        jumper.close()
    assert s.link.refused == 1 and s.link.stopped == "reference_jump" and s.outcome.fault == "reference_jump"
    assert s.link.periods == 51


def test_malformed_datagrams_are_counted_on_every_port_and_crash_neither_side(kinematics):
    spec = demo_spec("IAF-L", 0, None, 2.0)
    pc = ThreadedPc(kinematics, "IAF-L")
    garbage = [b"\xff\xff\xff", b"", os.urandom(64), b"\x08\x01"]
    five = egm_pb2.EgmSensor()
    five.header.seqno = 10**6
    five.planned.joints.joints.extend([0.0] * 5)
    nan = egm_pb2.EgmSensor()
    nan.header.seqno = 10**6 + 1
    nan.planned.joints.joints.extend([math.nan] * 6)
    bad_robot = egm_pb2.EgmRobot()
    bad_robot.header.seqno = 3
    bad_robot.feedBack.joints.joints.extend([1.0, 2.0])
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    stop = threading.Event()

    def spray(robot_port):
        while not stop.is_set():
            for d in garbage:
                tx.sendto(d, ("127.0.0.1", pc.guide.egm_port))
                tx.sendto(d, ("127.0.0.1", pc.ft.port))
            tx.sendto(bad_robot.SerializeToString(), ("127.0.0.1", pc.guide.egm_port))
            if robot_port:
                for d in (*garbage, five.SerializeToString(), nan.SerializeToString()):
                    tx.sendto(d, ("127.0.0.1", robot_port))
            time.sleep(0.01)

    from sim import virtual_irc5

    ports = []
    original = virtual_irc5.EgmLink.__init__

    def remember(self, *a, **kw):  # learn the robot's port to spray it too
        original(self, *a, **kw)
        ports.append(self.port)
        threading.Thread(target=spray, args=(self.port,), daemon=True).start()

    virtual_irc5.EgmLink.__init__ = remember
    try:
        s = run_session(spec, pc.config(realtime=False))
    finally:
        virtual_irc5.EgmLink.__init__ = original
        stop.set()
    report = pc.join()
    tx.close()
    assert s.outcome.end in ("released", "timeout") and s.link.stopped == ""
    assert s.link.malformed > 0 and report.malformed > 0 and pc.ft.malformed > 0
    assert s.link.missed == 0 and s.link.received == s.link.periods  # the real answers all got through


def test_the_pc_side_reports_a_missing_ft_stream(kinematics):
    from controller.controller import AdmittanceController

    ft = UdpFtSource(0)
    guide = EgmGuide(AdmittanceController(ControllerConfig(), kinematics), GuideConfig(egm_port=0), ft)
    m = egm_pb2.EgmRobot()
    m.header.seqno = 1
    m.feedBack.joints.joints.extend([0.0] * 6)
    m.feedBack.time.sec, m.feedBack.time.usec = 1, 0
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    tx.sendto(m.SerializeToString(), ("127.0.0.1", guide.egm_port))
    with pytest.raises(GuideError, match="FT stream"):
        guide.serve()
    tx.close()
    ft.close()


def test_cli_egm_demo_prints_the_report(capsys):
    import json

    from experiments.cli import main

    code = main(["egm-demo", "--seconds", "2", "--technique", "IAF-L"])
    report = json.loads(capsys.readouterr().out)
    for key in ("periods", "packets", "round_trip_us", "max_tracking_rad", "metrics", "metrics_within_tolerance"):
        assert key in report
    assert 500 <= report["periods"] <= 551 and report["packets"]["lost"] == 0  # the trial and its hands-off check, at least 2 s
    assert code == (0 if report["metrics_within_tolerance"] else 1)
    assert main(["egm-demo", "--seconds", "0.5"]) == 2


def test_struct_layout_is_the_documented_72_bytes():
    assert FT_DATAGRAM.size == 72 == struct.calcsize("<4sIQd6d")


# --- the PC side's handling of backlogs, clocks and restarts (a scripted robot) ------------------------------------


def robot_message(seq, t_s, q_deg=(0.0, 10.0, 20.0, 0.0, 30.0, 0.0)):
    m = egm_pb2.EgmRobot()
    m.header.seqno = seq
    m.feedBack.joints.joints.extend(q_deg)
    m.feedBack.time.sec, m.feedBack.time.usec = int(t_s), round(1e6 * (t_s - int(t_s)))
    return m.SerializeToString()


class ScriptedRobot:
    """A guide in a thread and a socket to script the robot side with."""

    def __init__(self, kinematics, **guide_kw):
        from controller.controller import AdmittanceController

        self.ft = UdpFtSource(0)
        cfg = GuideConfig(egm_port=0, goal_world_m=GOAL, idle_timeout_s=0.3, **guide_kw)
        self.guide = EgmGuide(AdmittanceController(ControllerConfig.preset("IAF-L"), kinematics), cfg, self.ft)
        self.egm_port = self.guide.egm_port  # (the guide closes its socket when the session ends)
        self.tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.tx.bind(("127.0.0.1", 0))
        self.tx.settimeout(2.0)
        self.report = None
        self.thread = threading.Thread(target=lambda: setattr(self, "report", self.guide.serve()), daemon=True)

    def ft_sample(self, seq, t_s, w=(0.0, 0.0, 0.0, 0.0, 0.0, 0.0)):
        self.tx.sendto(encode(seq, t_s, np.array(w)), ("127.0.0.1", self.ft.port))

    def send(self, data):
        self.tx.sendto(data, ("127.0.0.1", self.egm_port))

    def answer(self):
        m = egm_pb2.EgmSensor()
        m.ParseFromString(self.tx.recv(65536))
        return m

    def finish(self):
        self.thread.join(timeout=5)
        self.tx.close()
        self.ft.close()
        return self.report


def test_after_a_hiccup_only_the_newest_message_is_answered_with_a_sample_of_its_own_time(kinematics):
    r = ScriptedRobot(kinematics)
    # the hiccup: after its first answer the guide stalls until the backlog below is queued (without the stall, a
    # loaded machine can let it read message 2 before 3..6 are sent)
    backlog_queued, send = threading.Event(), r.guide.egm.send_to_robot

    def send_then_stall(*args, **kwargs):
        sent = send(*args, **kwargs)
        backlog_queued.wait(5.0)
        return sent

    r.guide.egm.send_to_robot = send_then_stall
    for i in range(30):
        r.ft_sample(i, 0.004 * i)  # hands-off samples up to t = 0.116 s
    r.send(robot_message(1, 0.12))  # the first message starts the session
    r.thread.start()
    assert r.answer().RAPIDtoRobot.dnum[0] == 1.0
    for i in range(30, 60):  # a backlog: messages 2..6 queued, and samples newer than most of them
        r.ft_sample(i, 0.004 * i)
    for seq in range(2, 7):
        r.send(robot_message(seq, 0.12 + 0.004 * (seq - 1)))
    backlog_queued.set()
    assert r.answer().RAPIDtoRobot.dnum[0] == 6.0  # the present, not the past
    time.sleep(0.6)  # idle: the session ends
    report = r.finish()
    assert report.stale == 4 and report.periods == 2 and report.end == "idle"
    assert report.first_fault == ""  # no sample from the message's future (no SENSOR_TIME hold)


def test_the_ft_stream_is_read_while_waiting_for_the_robot(kinematics):
    r = ScriptedRobot(kinematics)
    r.thread.start()
    for i in range(600):  # 2.4 s of samples at 250 Hz (in bursts of 10): more than the socket buffer holds (~256)
        r.ft_sample(i, 0.004 * i)
        if i % 10 == 9:
            time.sleep(0.04)
    time.sleep(0.2)
    r.send(robot_message(1, 2.4))
    assert r.answer().RAPIDtoRobot.dnum[0] == 1.0
    report = r.finish()
    assert report.ft_received == 600 and report.tare == "stream" and report.first_fault == ""


def test_a_robot_that_restarts_its_sequence_ends_the_session(kinematics):
    r = ScriptedRobot(kinematics)
    for i in range(30):
        r.ft_sample(i, 0.004 * i)
    r.thread.start()
    for seq in range(100, 110):
        r.send(robot_message(seq, 0.12 + 0.004 * seq))
        r.answer()
    for seq in range(30):  # EGM restarted from 0: never answered, and the idle timer is not fooled
        r.send(robot_message(seq, 1.0 + 0.004 * seq))
        time.sleep(0.002)
    report = r.finish()
    assert report.end == "sequence_reset" and report.out_of_order == 25 and report.periods == 10
