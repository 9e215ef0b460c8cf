"""`vaf view`: open recordings (.rrd) in the rerun viewer, or save a screenshot; live-viewing helpers.

The viewer is the `rerun` executable of the rerun-sdk package; it needs a display (X11 or Wayland).
Headless, run it under a virtual display (`xvfb-run vaf view ...`, with a Vulkan or GL software driver
such as Mesa's llvmpipe). --screenshot opens the recording with the time cursor at its end and saves
the window with the viewer's own --screenshot-to; a picture the viewer saved at a higher pixel density
(a scale factor of 2 under Xvfb) is scaled down to --window-size (Pillow, a matplotlib dependency).
The viewer logs only errors then (RUST_LOG=error unless set): its warnings (software rasteriser, running
in a container) would show as notifications over the picture.

Several files (`vaf view A.rrd B.rrd`, e.g. VAF and IAF-L of one volunteer) are merged into one temporary
recording, each under its own entity-path prefix (its file stem), so they share the timeline "sim_time"
and one time cursor; the layout puts them side by side, one column each (sim/recorder.py, merge_recordings).

`add_live_arguments` gives `vaf record` and `vaf interactive` --spawn [PORT] (start a viewer on this
machine, or use the one already listening on PORT) and --connect ADDR (a viewer or gRPC server elsewhere,
rerun+http://HOST:PORT/proxy); `live_urls` checks them and returns where to stream.
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from experiments.cli.arguments import int_in
from experiments.errors import ExperimentConfigError, ExperimentError

HELP = "open recordings (.rrd) in the rerun viewer (several: side by side on one timeline), or save a screenshot"
EXIT_NO_VIEWER = 1
SPAWN_TIMEOUT_S = 30.0  # a spawned viewer must listen within this (software rendering starts slowly)
CONNECT_TIMEOUT_S = 3.0  # --connect: the viewer must accept a connection within this


def _window_size(text: str) -> str:
    if not re.fullmatch(r"[1-9][0-9]{2,3}x[1-9][0-9]{2,3}", text):
        raise argparse.ArgumentTypeError(f"{text!r} is not a window size; valid: WIDTHxHEIGHT, each 100 to 9999 pixels")
    return text


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("files", type=Path, nargs="+", metavar="FILE.rrd",
                        help="recording(s) written by vaf record; several are shown side by side on one timeline")
    parser.add_argument("--screenshot", type=Path, metavar="PNG", help="save a screenshot of the viewer here and quit")
    parser.add_argument("--window-size", type=_window_size, default="1600x1000", metavar="WxH",
                        help="viewer window size for --screenshot (default 1600x1000)")


def rerun_executable() -> str | None:
    """The viewer installed with rerun-sdk: next to this Python first, else on PATH."""
    beside = Path(sys.executable).parent / "rerun"
    return str(beside) if beside.is_file() else shutil.which("rerun")


def rerun_binary() -> str | None:
    """The viewer's native executable (rerun-sdk's `rerun` script only runs it as a child process): a process
    started from it is the viewer itself, so its id is the viewer's. Else `rerun_executable()`."""
    try:
        import rerun_cli
    except ImportError:
        return rerun_executable()
    native = Path(rerun_cli.__file__).parent / ("rerun.exe" if sys.platform == "win32" else "rerun")
    return str(native) if native.is_file() else rerun_executable()


def has_display() -> bool:
    return sys.platform in ("darwin", "win32") or bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def run(args: argparse.Namespace) -> int:
    missing = [str(f) for f in args.files if not f.is_file()]
    if missing:
        raise ExperimentConfigError(f"recording(s) {', '.join(map(repr, missing))} do not exist "
                                    f"(write one with vaf record --out FILE.rrd)")
    viewer = rerun_executable()
    if viewer is None:
        print("vaf view: error: the rerun viewer is not installed (pip install rerun-sdk==0.41.0)", file=sys.stderr)
        return EXIT_NO_VIEWER
    shown = " ".join(map(str, args.files))
    if not has_display():
        print(f"vaf view: error: no display (DISPLAY and WAYLAND_DISPLAY are unset); run it where there is one, "
              f"or under a virtual display: xvfb-run vaf view {shown}", file=sys.stderr)
        return EXIT_NO_VIEWER
    from sim.errors import SimConfigError
    from sim.recorder import APPLICATION_ID, blueprint, merge_recordings, records_belief, records_stages

    with tempfile.TemporaryDirectory() as tmp:
        prefixes: tuple[str, ...] = ("",)
        labels: tuple[str, ...] = ()
        recording = args.files[0]
        if len(args.files) > 1:
            recording = Path(tmp) / "side_by_side.rrd"
            try:
                prefixes, labels = merge_recordings(args.files, recording)
            except SimConfigError as exc:
                raise ExperimentConfigError(str(exc)) from None
        command = [viewer, str(recording), "--bind", "127.0.0.1"]
        if args.screenshot is None:
            return subprocess.run(command).returncode
        args.screenshot.parent.mkdir(parents=True, exist_ok=True)
        layout = Path(tmp) / "at_end.rbl"
        try:  # a multi-goal recording's law tab shows its belief; one with stability stages gets their tab
            multi_goal = [records_belief(f) for f in args.files]
            stages = [records_stages(f) for f in args.files]
        except (OSError, ValueError, RuntimeError) as exc:
            raise ExperimentConfigError(f"a recording cannot be read ({exc})") from None
        blueprint(play_state="following", prefixes=prefixes, labels=labels, multi_goal=multi_goal,
                  stages=stages).save(APPLICATION_ID, layout)
        quiet = {**os.environ, "RUST_LOG": os.environ.get("RUST_LOG", "error")}  # no warning toasts in the picture
        done = subprocess.run(
            [*command, str(layout), "--screenshot-to", str(args.screenshot), "--window-size", args.window_size],
            capture_output=True, text=True, env=quiet,
        )
    if done.returncode != 0 or not args.screenshot.is_file():
        last = (done.stderr.strip().splitlines() or ["no output"])[-1]
        raise ExperimentError(f"the viewer could not take the screenshot (exit {done.returncode}): {last}")
    _fit_to_window(args.screenshot, args.window_size)
    print(f"screenshot of {shown} -> {args.screenshot}")
    return 0


def _fit_to_window(png: Path, window_size: str) -> None:
    """Scale a screenshot saved at a higher pixel density down to the window size WxH (aspect kept)."""
    try:
        from PIL import Image
    except ImportError:  # keep the viewer's picture as it is
        return
    width, height = (int(v) for v in window_size.split("x"))
    with Image.open(png) as image:
        if image.width <= width and image.height <= height:
            return
        image.load()
    scale = min(width / image.width, height / image.height)
    image.resize((round(image.width * scale), round(image.height * scale)), Image.Resampling.LANCZOS).save(png)


# --- live viewing: vaf record / vaf interactive --spawn, --connect --------------------------------------


def viewer_address(text: str) -> str:
    """argparse type of --connect: a rerun viewer's address (sim.recorder.viewer_url), the error naming the text."""
    from sim.errors import SimConfigError
    from sim.recorder import viewer_url

    try:
        return viewer_url(text)
    except SimConfigError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def add_live_arguments(parser: argparse.ArgumentParser) -> None:
    """--spawn [PORT] and --connect ADDR: stream the recording to a rerun viewer while it is made."""
    from sim.recorder import VIEWER_PORT

    parser.add_argument("--spawn", type=int_in(1024, 65535), nargs="?", const=VIEWER_PORT, metavar="PORT",
                        help=f"stream to a rerun viewer on this machine: the one listening on PORT (default {VIEWER_PORT}), "
                             "else a new one (needs a display)")
    parser.add_argument("--connect", type=viewer_address, metavar="ADDR",
                        help="stream to the rerun viewer (or gRPC server) at ADDR: rerun+http://HOST:PORT/proxy "
                             "(HOST:PORT and PORT are short for it)")


def _listening(host: str, port: int, timeout_s: float) -> bool:
    try:
        with socket.create_connection((host, port), timeout=timeout_s):
            return True
    except OSError:
        return False


def spawn_viewer(port: int, wait_s: float = SPAWN_TIMEOUT_S) -> tuple[str, int | None]:
    """A rerun viewer listening on 127.0.0.1:`port`: the one already there, else a new one (detached, it stays
    open after vaf exits). Returns its url and the new viewer's process id (None: it was already running)."""
    url = f"rerun+http://127.0.0.1:{port}/proxy"
    if _listening("127.0.0.1", port, 0.5):
        return url, None
    viewer = rerun_binary()
    if viewer is None:
        raise ExperimentError("--spawn: the rerun viewer is not installed (pip install rerun-sdk==0.41.0)")
    if not has_display():
        raise ExperimentConfigError(f"--spawn {port}: no display (DISPLAY and WAYLAND_DISPLAY are unset) for the viewer; "
                                    "stream to a viewer elsewhere with --connect ADDR, or write --out FILE.rrd")
    proc = subprocess.Popen(
        [viewer, "--port", str(port), "--bind", "127.0.0.1", "--hide-welcome-screen", "--expect-data-soon"],
        stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True,
    )
    deadline = time.monotonic() + wait_s
    while not _listening("127.0.0.1", port, 0.5):
        if proc.poll() is not None:
            raise ExperimentError(f"--spawn {port}: the rerun viewer exited with code {proc.returncode} before listening")
        if time.monotonic() > deadline:
            raise ExperimentError(f"--spawn {port}: the rerun viewer (pid {proc.pid}) did not listen within {wait_s:.0f} s")
        time.sleep(0.1)
    return url, proc.pid


def live_urls(args: argparse.Namespace) -> list[str]:
    """Where to stream (--spawn, --connect), each checked to accept a connection; spawns the viewer if asked."""
    from sim.recorder import viewer_host_port

    urls = []
    if args.spawn is not None:
        url, pid = spawn_viewer(args.spawn)
        print(f"streaming to the rerun viewer at {url}" + (f" (started it: pid {pid})" if pid else " (already running)"))
        urls.append(url)
    if args.connect is not None:
        host, port = viewer_host_port(args.connect)
        if not _listening(host, port, CONNECT_TIMEOUT_S):
            raise ExperimentConfigError(f"--connect {args.connect!r}: nothing accepts connections at {host}:{port}; "
                                        "start a viewer there (rerun), or use --spawn")
        if args.connect not in urls:
            urls.append(args.connect)
    return urls
