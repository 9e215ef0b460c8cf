"""`vaf`: the testbed's command line.

A command is one line in COMMANDS: (name, module), where the module defines HELP (one line),
add_arguments(parser) and run(args) -> exit code. A benchmark is one line in BENCHMARKS:
(name, module), where the module defines main(argv) -> exit code; `vaf bench NAME ARGS...` calls it.
Bad arguments and bad configuration print one line naming the bad value and exit with code 2.
"""

from __future__ import annotations

import argparse
import importlib
import importlib.metadata
import sys
from collections.abc import Sequence
from typing import Any, NoReturn

from experiments.errors import ExperimentError

COMMANDS = (
    ("campaign", "experiments.cli.campaign"),
    ("record", "experiments.cli.record"),
    ("view", "experiments.cli.view"),
    ("interactive", "experiments.cli.interactive"),
    ("gym-baselines", "experiments.cli.gym_baselines"),
    ("unknown-goal", "experiments.cli.unknown_goal"),
    ("multi-goal", "experiments.cli.multi_goal"),
    ("stability", "experiments.cli.stability"),
    ("faults", "experiments.cli.faults"),
    ("guide", "experiments.cli.guide"),
    ("virtual-robot", "experiments.cli.virtual_robot"),
    ("egm-demo", "experiments.cli.egm_demo"),
)
BENCHMARKS = (
    ("sim", "experiments.bench.sim"),
    ("controller", "experiments.bench.controller"),
    ("qp", "experiments.bench.qp"),
    ("axis-fidelity", "experiments.bench.axis_fidelity"),
    ("axis-campaign", "experiments.bench.axis_campaign"),
)
DISTRIBUTION = "vaf-testbed"
EXIT_USAGE = 2
EXIT_INTERRUPTED = 130


class _Parser(argparse.ArgumentParser):
    """An ArgumentParser whose errors are one line (no usage dump) and exit with code 2; no abbreviated flags."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        kwargs.setdefault("allow_abbrev", False)  # a misspelt flag is an error, not a guess
        super().__init__(*args, **kwargs)

    def error(self, message: str) -> NoReturn:
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def _run_bench(args: argparse.Namespace) -> int:
    module = dict(BENCHMARKS)[args.benchmark]
    try:
        main = importlib.import_module(module).main
    except ModuleNotFoundError as exc:
        if exc.name != module:
            raise
        raise ExperimentError(f"benchmark {args.benchmark!r} is not available: module {module} does not exist yet") from None
    return int(main(list(args.args)) or 0)


def installed_version() -> str:
    """The installed distribution's version, or "unknown" when the code runs without being installed."""
    try:
        return importlib.metadata.version(DISTRIBUTION)
    except importlib.metadata.PackageNotFoundError:
        return "unknown"


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The whole command line; with `command` (one of COMMANDS) only that command's, so that the other commands'
    modules are not imported (some take a second or more: gymnasium and scipy.signal, rerun)."""
    parser = _Parser(prog="vaf", description="Testbed for hand-guided robots: goal-driven variable admittance on an ABB IRB140.")
    parser.add_argument("--version", action="version", version=f"%(prog)s {installed_version()}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND", parser_class=_Parser)
    commands = [c for c in COMMANDS if c[0] == command] or COMMANDS
    for name, module_name in commands:
        module = importlib.import_module(module_name)
        p = sub.add_parser(name, help=module.HELP, description=module.HELP)
        module.add_arguments(p)
        p.set_defaults(run=module.run)
    bench = sub.add_parser("bench", help="speed benchmarks: " + ", ".join(n for n, _ in BENCHMARKS),
                           description="Run a benchmark; arguments after its name are passed to it.")
    bench.add_argument("benchmark", choices=[n for n, _ in BENCHMARKS])
    bench.add_argument("args", nargs=argparse.REMAINDER, help="arguments of the benchmark (see vaf bench NAME --help)")
    bench.set_defaults(run=_run_bench)
    return parser


RESUMABLE_COMMANDS = ("campaign", "unknown-goal", "multi-goal", "stability")  # sweeps whose finished trials are kept


def main(argv: Sequence[str] | None = None) -> int:
    from controller.errors import ConfigError
    from sim.errors import SimConfigError

    argv = sys.argv[1:] if argv is None else list(argv)
    named = next((a for a in argv if not a.startswith("-")), None)  # the command (the top level's flags take no value)
    args = build_parser(named).parse_args(argv)
    try:
        return int(args.run(args))
    except (ExperimentError, ConfigError, SimConfigError) as exc:  # bad input, wherever it was found
        print(f"vaf {args.command}: error: {' '.join(str(exc).splitlines())}", file=sys.stderr)
        return EXIT_USAGE
    except OSError as exc:  # the file system refused something the checks did not foresee (e.g. a full disk)
        print(f"vaf {args.command}: error: {' '.join(str(exc).splitlines())}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        if args.command in RESUMABLE_COMMANDS:
            print(f"vaf {args.command}: interrupted; finished trials are saved, rerun the same command to resume",
                  file=sys.stderr)
        else:
            print(f"vaf {args.command}: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED


if __name__ == "__main__":
    sys.exit(main())
