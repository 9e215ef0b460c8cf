"""`vaf faults`: inject every fault kind into a VAF and an IAF-L known-goal trial and report what the controller did.

Writes DIR/faults.csv (one row per (kind, technique)) and DIR/faults.md (the table, the verdict and the
definitions; experiments/faults/campaign.py), prints the table and a verdict line, and exits 0 when every
applicable fault was detected, held within the speed cap and reported, 1 otherwise.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from experiments.sweeps.executors import MAX_WORKERS
from experiments.cli.arguments import int_in
from experiments.sweeps.table_io import writable_dir

HELP = "inject every fault kind into a VAF and an IAF-L trial: detected, held within the speed cap, reported?"
DEFAULT_OUT = Path("results/faults")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT, metavar="DIR", help=f"results folder (default {DEFAULT_OUT})")
    parser.add_argument("--workers", type=int_in(1, MAX_WORKERS), default=1, metavar="W",
                        help="parallel trials (default 1: in this process; the 22 trials take a few tens of seconds)")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")


def run(args: argparse.Namespace) -> int:
    from experiments.faults.campaign import (
        CSV_FILE,
        MD_FILE,
        FaultCampaignConfig,
        markdown_table,
        render_markdown,
        run_fault_campaign,
        verdict,
        write_csv,
    )
    from controller.config import ControllerConfig

    cfg = FaultCampaignConfig()
    writable_dir(args.out)  # before 22 trials, not after
    n = len(cfg.kinds) * len(cfg.techniques)
    print(f"fault injection: {len(cfg.kinds)} kinds x {', '.join(cfg.techniques)} = {n} trials, fault at "
          f"{cfg.start_s:g} s, {args.workers} worker(s) -> {args.out}", flush=True)  # fmt: skip
    rows = run_fault_campaign(cfg, args.workers, progress=not args.quiet)
    cap = min(ControllerConfig.preset(t).safety.speed_max_m_s for t in cfg.techniques)
    v = verdict(rows, cap)
    write_csv(rows, args.out / CSV_FILE)
    (args.out / MD_FILE).write_text(render_markdown(cfg, rows, v), encoding="utf-8")
    print(markdown_table(rows))
    print(f"{v.line}; see {args.out / MD_FILE}", flush=True)
    return 0 if v.ok else 1
