"""`vaf egm-demo`: the PC side (`vaf guide`, its own process) and the virtual IRC5 (sim/virtual_irc5.py) on
localhost for one scripted trial, and the same trial run in process, side by side.

The trial is the known-goal campaign's (its geometry, volunteer `volunteer` of its population, the seed the
campaign gives repetition 0 of that volunteer and technique) with the operator's time limit set to the session's
length; the session lasts `seconds` of real time (hands off after the trial). The two runs agree exactly when
every period's answer comes in time (the only differences are the degrees of EGM's joint fields and the
microseconds of its clock); a period whose answer misses its deadline holds the last reference, which changes
the trial a little. `TOLERANCE` is how far apart their metrics may be for the demo to call them consistent.
"""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
import time
from typing import Any, NamedTuple

from experiments.errors import ExperimentError

# metric: (absolute tolerance, relative tolerance): |egm - in process| <= abs + rel * |in process|
TOLERANCE = {
    "completion_time_s": (0.02, 0.0),  # five periods
    "position_error_m": (0.005, 0.0),
    "path_length_m": (0.0, 0.02),
    "energy_abs_J": (0.0, 0.05),
    "impulse_Ns": (0.0, 0.02),
}
READY = "ready"
PC_START_TIMEOUT_S = 60.0


def demo_spec(technique: str, volunteer: int, seed: int | None, seconds: float, config_path: Any = None) -> Any:
    """The campaign's trial of `volunteer` and `technique` (repetition 0's seed unless `seed`), its operator's time
    limit `seconds`."""
    from experiments.known_goal.config import CampaignConfig
    from experiments.known_goal.trials import make_task, population_seed, trial_seed, trial_volunteer
    from human_model.population import Population
    from sim.trial import TrialSpec

    cfg = CampaignConfig.load(config_path) if config_path is not None else CampaignConfig()
    exp = cfg.experiment
    if technique not in exp.techniques:
        raise ExperimentError(f"--technique {technique!r} is not valid; choose one of {', '.join(exp.techniques)}")
    if not 0 <= volunteer < exp.volunteers:
        raise ExperimentError(f"--volunteer {volunteer} is out of range; valid: 0 to {exp.volunteers - 1}")
    s = seed if seed is not None else trial_seed(exp.seed, volunteer, technique, 0)
    person = trial_volunteer(exp, Population(exp.volunteers, population_seed(exp)).volunteers[volunteer], s)
    task = dataclasses.replace(make_task(exp), time_limit_s=float(seconds))
    return TrialSpec(cfg.controller(technique), person, task, s, cfg.sim)


def start_pc(controller: Any, goal: tuple[float, float, float], folder: str) -> tuple[subprocess.Popen, int, int]:
    """`vaf guide` with the ControllerConfig `controller` (written to `folder`) in its own process on free local
    ports; (process, EGM port, FT port) once it listens (ExperimentError if it does not within PC_START_TIMEOUT_S)."""
    import selectors
    from pathlib import Path

    config = Path(folder) / "pc_controller.toml"
    config.write_text(controller.dumps(), encoding="utf-8")
    goal_text = ",".join(repr(float(v)) for v in goal)
    cmd = [sys.executable, "-m", "experiments.cli", "guide", "--egm-port", "0", "--ft", "udp:0", "--config", str(config),
           "--goal", goal_text, "--first-timeout", str(PC_START_TIMEOUT_S)]  # fmt: skip
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert proc.stdout is not None
    deadline = time.monotonic() + PC_START_TIMEOUT_S
    with selectors.DefaultSelector() as sel:
        sel.register(proc.stdout, selectors.EVENT_READ)
        while (left := deadline - time.monotonic()) > 0 and sel.select(left):
            line = proc.stdout.readline()
            if not line:
                break
            if line.startswith(READY):
                fields = dict(part.split("=", 1) for part in line.split()[1:])
                return proc, int(fields["egm"]), int(fields["ft"])
    stop(proc)
    err = proc.stderr.read() if proc.stderr is not None else ""
    raise ExperimentError(f"the PC side (vaf guide) did not start: {err.strip()[-500:]}")


def stop(proc: subprocess.Popen) -> None:
    """Kill the process if it still runs, and reap it."""
    if proc.poll() is None:
        proc.kill()
    proc.wait(timeout=10)


def pc_report(proc: subprocess.Popen, timeout_s: float = 10.0) -> dict[str, Any]:
    """The PC side's JSON report (its last stdout line) once it has ended."""
    try:
        out, err = proc.communicate(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, err = proc.communicate()  # also reaps it
    lines = [ln for ln in out.splitlines() if ln.startswith("{")]
    if not lines:
        raise ExperimentError(f"the PC side ended without a report (exit {proc.returncode}): {err.strip()[-500:]}")
    return json.loads(lines[-1])


def lost_packets(link: Any, pc: dict[str, Any]) -> int:
    """Datagrams that never arrived: EgmRobot the PC did not receive, and EgmSensor the robot side did not read
    (every answer it read counts: in time, late, out of order or malformed)."""
    to_pc = link.sent - pc["received"]
    to_robot = pc["sent"] - (link.received + link.late + link.out_of_order + link.malformed)
    return to_pc + to_robot


class MetricCheck(NamedTuple):
    name: str
    egm: float
    in_process: float
    difference: float
    tolerance: float
    ok: bool


def compare_metrics(egm: Any, ref: Any) -> list[MetricCheck]:
    """Each TOLERANCE metric of the EGM trial against the in-process one."""
    out = []
    for name, (abs_tol, rel_tol) in TOLERANCE.items():
        a, b = float(getattr(egm, name)), float(getattr(ref, name))
        tol = abs_tol + rel_tol * abs(b)
        out.append(MetricCheck(name, a, b, a - b, tol, bool(abs(a - b) <= tol)))
    return out


def run_demo(technique: str = "VAF", seconds: float = 10.0, volunteer: int = 0, seed: int | None = None,
             config_path: Any = None) -> dict[str, Any]:
    """Both sides on localhost for `seconds` of real time, then the in-process trial; the JSON report."""
    from experiments.known_goal.metrics import MetricsConfig, compute_metrics
    from sim.trial import run_trial
    from sim.virtual_irc5 import VirtualIrc5Config, run_session

    import tempfile

    spec = demo_spec(technique, volunteer, seed, seconds, config_path)
    goal = tuple(spec.task.p_goal_world)
    with tempfile.TemporaryDirectory() as folder:
        proc, egm_port, ft_port = start_pc(spec.controller, goal, folder)  # the same controller as the in-process run
        try:
            session = run_session(spec, VirtualIrc5Config(egm_port=egm_port, ft_port=ft_port), session_s=seconds)
            pc = pc_report(proc)
        finally:
            stop(proc)
    ref = run_trial(spec)
    mcfg = MetricsConfig()
    goal_xy = (goal[0], goal[1])
    m_egm = compute_metrics(session.t_s, session.p_grip, session.f_hand, session.outcome.t_end_s, session.outcome.end,
                            goal_xy, mcfg)  # fmt: skip
    m_ref = compute_metrics(ref.log.t_s, ref.log.p_grip, ref.log.f_hand, ref.outcome.t_end_s, ref.outcome.end, goal_xy, mcfg)
    link = session.link
    lost = lost_packets(link, pc)
    checks = compare_metrics(m_egm, m_ref)
    return {
        "technique": technique,
        "seconds": seconds,
        "session_wall_s": round(session.session_s, 3),
        "periods": link.periods,
        "packets": {"robot_sent": link.sent, "pc_received": pc["received"], "pc_sent": pc["sent"],
                    "robot_received": link.received, "lost": lost, "late": link.late, "missed": link.missed,
                    "malformed": link.malformed + pc["malformed"], "out_of_order": link.out_of_order + pc["out_of_order"],
                    "stale": pc["stale"], "refused": link.refused, "ft_sent": link.ft_sent,
                    "ft_received": pc["ft_received"]},
        "round_trip_us": {"median": round(link.round_trip_us_median, 1), "p99": round(link.round_trip_us_p99, 1)},
        "pc_step_us": {"median": round(pc["step_us_median"], 1), "p99": round(pc["step_us_p99"], 1)},
        "max_tracking_rad": link.max_tracking_rad,
        "robot_stopped": link.stopped,
        "pc_end": pc["end"],
        "trial": {"egm": {"end": str(session.outcome.end), "fault": str(session.outcome.fault)},
                  "in_process": {"end": str(ref.outcome.end), "fault": str(ref.outcome.fault)}},
        "metrics": {c.name: {"egm": c.egm, "in_process": c.in_process, "difference": c.difference,
                             "tolerance": c.tolerance, "ok": c.ok} for c in checks},
        "metrics_within_tolerance": all(c.ok for c in checks) and str(session.outcome.end) == str(ref.outcome.end),
    }
