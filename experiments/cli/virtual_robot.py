"""`vaf virtual-robot`: the simulator as a virtual IRC5 (sim/virtual_irc5.py). It runs one known-goal trial of
the campaign in real time, sends EGM feedback to the PC side's port every 4 ms, applies the joint references it
gets back, and streams the FT reading to the PC side's FT port; prints the link's report as JSON at the end.
Start the PC side (`vaf guide`) first. Needs the extra `[robot]` (abb-robot-client).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from experiments.cli.arguments import int_in

HELP = "the simulator as a virtual IRC5: EGM feedback to a PC side (`vaf guide`), its references applied in real time"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--egm-port", type=int_in(1, 65535), required=True, metavar="P", help="the PC side's EGM port")
    parser.add_argument("--ft-port", type=int_in(1, 65535), metavar="F", help="the PC side's FT port (default P+1)")
    parser.add_argument("--seconds", type=float, default=10.0, metavar="S", help="session length [s] (default 10)")
    parser.add_argument("--technique", default="VAF", metavar="T",
                        help="the technique whose campaign trial is run (the PC side's; default VAF)")
    parser.add_argument("--volunteer", type=int_in(0, 999), default=0, metavar="N", help="campaign volunteer (default 0)")
    parser.add_argument("--seed", type=int_in(0, 2**63 - 1), metavar="S", help="trial seed (default the campaign's)")
    parser.add_argument("--stall-periods", type=int_in(1, 250_000), default=25, metavar="N",
                        help="stop the motion after N periods without a reference (default 25: 100 ms)")
    parser.add_argument("--config", type=Path, metavar="FILE", help="campaign TOML (geometry, volunteers, sim)")


def run(args: argparse.Namespace) -> int:
    from experiments.egm_demo.demo import demo_spec
    from experiments.errors import ExperimentConfigError
    from sim.errors import SimError
    from sim.virtual_irc5 import VirtualIrc5Config, run_session

    if not 1.0 <= args.seconds <= 3600.0:
        raise ExperimentConfigError(f"--seconds {args.seconds!r} is out of range; valid: 1 to 3600")
    if args.ft_port is None and args.egm_port == 65535:
        raise ExperimentConfigError("--egm-port 65535 leaves no port P+1 for the FT stream; give --ft-port")
    spec = demo_spec(args.technique, args.volunteer, args.seed, args.seconds, args.config)
    cfg = VirtualIrc5Config(egm_port=args.egm_port, ft_port=args.ft_port or args.egm_port + 1,
                            stall_periods=args.stall_periods)  # fmt: skip
    try:
        session = run_session(spec, cfg, session_s=args.seconds)
    except SimError as exc:
        raise ExperimentConfigError(str(exc)) from None
    report = {"trial_end": str(session.outcome.end), "trial_fault": str(session.outcome.fault),
              "trial_t_end_s": session.outcome.t_end_s, "session_wall_s": session.session_s, **session.link._asdict()}
    print(json.dumps(report), flush=True)
    return 0
