"""`vaf interactive`: push the handle with the mouse in MuJoCo's viewer while the controller runs in real time.

See sim/interactive.py for the controls (F6-F9 technique, arrow keys goal) and how the mouse force
reaches the FT sensor.
"""

from __future__ import annotations

import argparse
import sys

from controller.config import PRESETS
from experiments.cli.arguments import int_in

HELP = "push the simulated handle with the mouse (MuJoCo viewer); switch techniques and move the goal live"
EXIT_NO_DISPLAY = 1


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--technique", choices=PRESETS, default="VAF", help="technique at the start (default VAF)")
    parser.add_argument("--seed", type=int_in(0, 2**63 - 1), default=0, metavar="S", help="FT sensor noise seed (default 0)")


def run(args: argparse.Namespace) -> int:
    from experiments.cli.view import has_display
    from sim.interactive import InteractiveSession, run_viewer

    if not has_display():
        print("vaf interactive: error: no display (DISPLAY and WAYLAND_DISPLAY are unset): the viewer needs one",
              file=sys.stderr)
        return EXIT_NO_DISPLAY
    run_viewer(InteractiveSession(args.technique, seed=args.seed))
    return 0
