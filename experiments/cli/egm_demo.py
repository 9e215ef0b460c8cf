"""`vaf egm-demo`: both EGM sides on localhost (`vaf guide` in its own process, the virtual IRC5 in this one) for
one scripted trial, then the same trial in process; prints one JSON report: periods, packets sent, received,
lost, late, round trip median/p99 [µs], max |q_ref - q| [rad], and the trial's metrics beside the in-process
ones with the tolerance each is held to (experiments/egm_demo/demo.py). Needs the extra `[robot]`.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from controller.config import PRESETS
from experiments.cli.arguments import int_in

HELP = "EGM on localhost: the PC side and the virtual IRC5 for one trial, against the same trial in process"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--seconds", type=float, default=10.0, metavar="S", help="session length [s] (default 10)")
    parser.add_argument("--technique", choices=PRESETS, default="VAF", help="controller preset (default VAF)")
    parser.add_argument("--volunteer", type=int_in(0, 999), default=0, metavar="N", help="campaign volunteer (default 0)")
    parser.add_argument("--seed", type=int_in(0, 2**63 - 1), metavar="S", help="trial seed (default the campaign's)")
    parser.add_argument("--config", type=Path, metavar="FILE", help="campaign TOML (geometry, volunteers, sim)")


def run(args: argparse.Namespace) -> int:
    from experiments.egm_demo.demo import run_demo
    from experiments.errors import ExperimentConfigError

    if not 1.0 <= args.seconds <= 600.0:
        raise ExperimentConfigError(f"--seconds {args.seconds!r} is out of range; valid: 1 to 600")
    report = run_demo(args.technique, args.seconds, args.volunteer, args.seed, args.config)
    print(json.dumps(report, indent=2), flush=True)
    return 0 if report["packets"]["lost"] == 0 and report["metrics_within_tolerance"] else 1
