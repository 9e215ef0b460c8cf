"""`vaf view`: open a recording (.rrd) in the rerun viewer, or save a screenshot of it.

The viewer is the `rerun` executable of the rerun-sdk package; it needs a display (X11 or Wayland).
Headless, run it under a virtual display (`xvfb-run vaf view ...`, with a Vulkan or GL software driver
such as Mesa's llvmpipe). --screenshot opens the recording with the time cursor at its end and saves
the window with the viewer's own --screenshot-to.
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

from experiments.errors import ExperimentConfigError, ExperimentError

HELP = "open a recording (.rrd) in the rerun viewer, or save a screenshot of it"
EXIT_NO_VIEWER = 1


def _window_size(text: str) -> str:
    if not re.fullmatch(r"[1-9][0-9]{2,3}x[1-9][0-9]{2,3}", text):
        raise argparse.ArgumentTypeError(f"{text!r} is not a window size; valid: WIDTHxHEIGHT, each 100 to 9999 pixels")
    return text


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("file", type=Path, metavar="FILE.rrd", help="recording written by vaf record")
    parser.add_argument("--screenshot", type=Path, metavar="PNG", help="save a screenshot of the viewer here and quit")
    parser.add_argument("--window-size", type=_window_size, default="1600x1000", metavar="WxH",
                        help="viewer window size for --screenshot (default 1600x1000)")


def rerun_executable() -> str | None:
    """The viewer installed with rerun-sdk: next to this Python first, else on PATH."""
    beside = Path(sys.executable).parent / "rerun"
    return str(beside) if beside.is_file() else shutil.which("rerun")


def has_display() -> bool:
    return sys.platform in ("darwin", "win32") or bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def run(args: argparse.Namespace) -> int:
    if not args.file.is_file():
        raise ExperimentConfigError(f"recording {str(args.file)!r} does not exist (write one with vaf record --out FILE.rrd)")
    viewer = rerun_executable()
    if viewer is None:
        print("vaf view: error: the rerun viewer is not installed (pip install rerun-sdk==0.41.0)", file=sys.stderr)
        return EXIT_NO_VIEWER
    if not has_display():
        print(f"vaf view: error: no display (DISPLAY and WAYLAND_DISPLAY are unset); run it where there is one, "
              f"or under a virtual display: xvfb-run vaf view {args.file}", file=sys.stderr)
        return EXIT_NO_VIEWER
    command = [viewer, str(args.file), "--bind", "127.0.0.1"]
    if args.screenshot is None:
        return subprocess.run(command).returncode
    from sim.recorder import APPLICATION_ID, blueprint

    args.screenshot.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        layout = Path(tmp) / "at_end.rbl"
        blueprint(play_state="following").save(APPLICATION_ID, layout)
        done = subprocess.run(
            [*command, str(layout), "--screenshot-to", str(args.screenshot), "--window-size", args.window_size],
            capture_output=True, text=True,
        )
    if done.returncode != 0 or not args.screenshot.is_file():
        last = (done.stderr.strip().splitlines() or ["no output"])[-1]
        raise ExperimentError(f"the viewer could not take the screenshot (exit {done.returncode}): {last}")
    print(f"screenshot of {args.file} -> {args.screenshot}")
    return 0
