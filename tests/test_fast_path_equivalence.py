"""The speed work (issue #14) changes no result: the quick campaign, run by the code as it is now, gives the trials the
reference implementation gave.

`tests/data/quick_campaign_reference_trials.csv` is the quick campaign's trials.csv (`vaf campaign --quick`: 5
volunteers x 4 techniques x 2 reps, seed 1) written by commit 6e231a9, the readable reference before any #14 fast
path (Pinocchio kinematics, numpy safety nets). Every text column must be equal and every number equal to 1e-9
relative (the fast paths reorder floating-point operations: the CasADi kinematics differ from Pinocchio's by
~1e-16; a deliberate 1-ulp perturbation of the measured force moved no metric of 80 trials by more than 4.4e-12).

If a change is meant to alter the results (a new operator model, a new metric), this test fails by design: check
the change is intended, then regenerate the file with `vaf campaign --quick --out DIR` and copy DIR/trials.csv
here, saying so in the commit.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

import pytest

from experiments.cli.campaign import QUICK
from experiments.known_goal.campaign import run_campaign
from experiments.known_goal.config import CampaignConfig

REFERENCE = Path(__file__).parent / "data" / "quick_campaign_reference_trials.csv"
REL_TOL = 1e-9
KEY = ("volunteer", "technique", "rep")


def _rows(path: Path) -> dict[tuple[str, ...], dict[str, str]]:
    with path.open(newline="") as f:
        return {tuple(r[k] for k in KEY): r for r in csv.DictReader(f)}


def _differences(ref: dict[str, str], new: dict[str, str]) -> list[str]:
    out = []
    for column, a in ref.items():
        b = new[column]
        try:
            x, y = float(a), float(b)
        except ValueError:
            if a != b:
                out.append(f"{column}: {a!r} != {b!r}")
            continue
        if math.isnan(x) and math.isnan(y):
            continue
        if not abs(x - y) <= REL_TOL * max(abs(x), abs(y)):
            out.append(f"{column}: {x!r} != {y!r}")
    return out


@pytest.fixture(scope="module")
def quick_campaign(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("quick") / "campaign"
    run_campaign(CampaignConfig().with_experiment(**QUICK), out, workers=2, progress=False)
    return out / "trials.csv"


def test_quick_campaign_gives_the_reference_trials(quick_campaign) -> None:
    ref, new = _rows(REFERENCE), _rows(quick_campaign)
    assert len(ref) == 40
    assert new.keys() == ref.keys()
    assert list(next(iter(new.values()))) == list(next(iter(ref.values()))), "the columns changed"
    diffs = {key: d for key in ref if (d := _differences(ref[key], new[key]))}
    assert not diffs, f"{len(diffs)} of {len(ref)} trials differ from the reference, e.g. {next(iter(diffs.items()))}"


def test_the_comparison_catches_a_difference() -> None:
    """The tolerance is relative and tight: a change in the 8th digit of a metric, a NaN or a changed end fails."""
    ref = {"completion_time_s": "8.204", "end": "released", "position_error_m": "0.0123456789"}
    assert _differences(ref, dict(ref)) == []
    assert _differences(ref, ref | {"position_error_m": "0.01234567890001"}) == []  # 8e-13 relative
    assert _differences(ref, ref | {"position_error_m": "0.0123456790"}) == [
        "position_error_m: 0.0123456789 != 0.012345679"]  # 8e-9 relative
    assert _differences(ref, ref | {"completion_time_s": "nan"}) == ["completion_time_s: 8.204 != nan"]
    assert _differences(ref, ref | {"end": "timeout"}) == ["end: 'released' != 'timeout'"]
