"""`vaf guide`: the PC side of EGM. The admittance controller answers a robot controller's EGM messages (a real
IRC5, or `vaf virtual-robot`), with the force from an FT stream (controller/egm_guide.py).

Prints `ready egm=PORT ft=PORT` once listening, and at the end one line of JSON: the session's report
(`controller.egm_guide.GuideReport`). Needs the extra `[robot]` (abb-robot-client).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from controller.config import PRESETS
from experiments.cli.arguments import int_in
from experiments.errors import ExperimentConfigError

HELP = "PC side of ABB EGM: run the admittance controller against a robot controller (real or `vaf virtual-robot`)"


def ft_source_text(text: str) -> int:
    """argparse type: 'udp:PORT' (the only source so far) -> the port."""
    kind, _, port = text.partition(":")
    if kind != "udp":
        raise argparse.ArgumentTypeError(f"{text!r}: the force/torque source must be udp:PORT")
    return int_in(0, 65535)(port)


def point(text: str) -> tuple[float, float, float]:
    try:
        values = tuple(float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not X,Y,Z in metres") from None
    if len(values) != 3:
        raise argparse.ArgumentTypeError(f"{text!r} is not X,Y,Z in metres")
    return values  # type: ignore[return-value]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--egm-port", type=int_in(0, 65535), required=True, metavar="P",
                        help="UDP port the robot controller sends EGM to (0: any free port, printed when ready)")
    parser.add_argument("--ft", type=ft_source_text, metavar="udp:PORT",
                        help="force/torque stream (controller/ft_source.py datagrams; default udp:P+1, udp:0 any free)")
    parser.add_argument("--host", default="127.0.0.1", metavar="ADDR",
                        help="address to listen on (default 127.0.0.1; a real robot: the PC's robot-network address)")
    parser.add_argument("--technique", choices=PRESETS, default="VAF", help="controller preset (default VAF)")
    parser.add_argument("--config", type=Path, metavar="FILE", help="controller TOML (controller.config.ControllerConfig)")
    parser.add_argument("--goal", type=point, default=(0.10, 0.50, 0.45), metavar="X,Y,Z",
                        help="the VAF's goal, world frame [m] (default the campaign's 0.10,0.50,0.45)")
    parser.add_argument("--first-timeout", type=float, default=30.0, metavar="S",
                        help="give up if no EGM message comes within S seconds (default 30)")
    parser.add_argument("--idle-timeout", type=float, default=0.5, metavar="S",
                        help="end the session when the robot is silent for S seconds (default 0.5)")


def run(args: argparse.Namespace) -> int:
    from controller.config import ControllerConfig
    from controller.controller import AdmittanceController
    from controller.egm_guide import EgmGuide, GuideConfig, GuideError
    from controller.ft_source import UdpFtSource
    from controller.kinematics import Kinematics

    controller_cfg = ControllerConfig.load(args.config) if args.config is not None else ControllerConfig.preset(args.technique)
    cfg = GuideConfig(egm_port=args.egm_port, host=args.host, goal_world_m=args.goal,
                      first_message_timeout_s=args.first_timeout, idle_timeout_s=args.idle_timeout)  # fmt: skip
    ft_port = args.ft if args.ft is not None else (args.egm_port + 1 if args.egm_port else 0)
    if ft_port > 65535:
        raise ExperimentConfigError(f"--egm-port {args.egm_port} leaves no port P+1 for the FT stream; give --ft udp:PORT")
    try:
        ft = UdpFtSource(ft_port, args.host)
    except OSError as exc:
        raise ExperimentConfigError(f"cannot listen for the FT stream on UDP {args.host}:{ft_port}: {exc}") from None
    try:
        guide = EgmGuide(AdmittanceController(controller_cfg, Kinematics()), cfg, ft)
        report = guide.serve(ready=lambda: print(f"ready egm={guide.egm_port} ft={ft.port}", flush=True))
    except GuideError as exc:
        raise ExperimentConfigError(str(exc)) from None
    finally:
        ft.close()
    print(f"vaf guide: {report.end} after {report.periods} periods; {report.malformed} malformed, "
          f"{report.out_of_order} out of order", file=sys.stderr)
    print(json.dumps(report._asdict()), flush=True)
    return 0
