"""The thesis's numbers (experiments/thesis.py) and its claims on the known-goal campaign (experiments/known_goal/claims.py)."""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest

from experiments.known_goal.claims import CLAIMS, TIME_RATIOS, TOLERANCES, Results, Status
from experiments.known_goal.config import CampaignConfig
from experiments.known_goal.metrics import PROFILE_POINTS
from experiments.known_goal.summary import DampingShape, mean_force_along_path_N, render_summary, summarise, thesis_claims
from experiments.known_goal.tables import DampingProfile, TrialRow
from experiments.known_goal.trials import TECHNIQUES
from experiments.thesis import THESIS

REPO = Path(__file__).resolve().parents[1]
THESIS_TEXT = REPO.parent / "shared" / "seeds" / "goal-driven-variable-admittance-thesis.txt"
CONSTANT_FILTERS = {"IAF-L": (10.0, 100.0), "IAF-M": (25.0, 250.0), "IAF-H": (40.0, 400.0)}
IDS = [c.id for c in CLAIMS]


def _rows(spec: dict[str, tuple[tuple[float, float], float, float, float]], end: str = "released") -> list[TrialRow]:
    """Two trials (two volunteers) per technique: (times [s], error [m], path [m], work [J]) of each technique."""
    return [
        TrialRow(v, t, 0, 0, 0, time_s, err_m, path_m, work_J, work_J, end == "released", end, "", ())
        for t, (times, err_m, path_m, work_J) in spec.items()
        for v, time_s in enumerate(times)
    ]


# Every claim of the thesis holds: times 1.05 / 0.70 / 0.30, VAF's spread smaller than IAF-L's, IAF-L < VAF < IAF-M
# < IAF-H in work, errors under 10 mm with VAF below IAF-L and about IAF-M's, VAF's path the shortest and the
# constant filters' growing with inertia.
AS_THESIS = _rows({"VAF": ((10.4, 10.6), 0.0040, 1.0, 19.0), "IAF-L": ((9.5, 10.5), 0.0060, 1.1, 18.0),
                   "IAF-M": ((14.0, 16.0), 0.0042, 1.2, 25.0), "IAF-H": ((34.0, 36.0), 0.0070, 1.3, 30.0)})
SHAPE_AS_THESIS = DampingShape(t_settle=0.30, settled_share=0.55, share_at_min=0.6, end_peak_fraction=0.9, mean_Ns_per_m=150.0)
# Every claim fails: VAF twice as slow as every filter and more spread, lowest work, a 20 mm error, the longest path,
# the constant filters' paths shortening with inertia, a damping profile unlike the thesis's.
CONTRARY = _rows({"VAF": ((15.0, 25.0), 0.020, 1.5, 10.0), "IAF-L": ((9.5, 10.5), 0.010, 1.3, 20.0),
                  "IAF-M": ((9.5, 10.5), 0.005, 1.2, 30.0), "IAF-H": ((9.5, 10.5), 0.005, 1.1, 40.0)})
SHAPE_CONTRARY = DampingShape(t_settle=0.70, settled_share=0.10, share_at_min=0.2, end_peak_fraction=0.2, mean_Ns_per_m=300.0)


def _results(rows: list[TrialRow], shape: DampingShape | None, techniques=TECHNIQUES) -> Results:
    by = {s.technique: s for s in summarise(rows, techniques)}
    return Results(by, shape, rows, {t: v for t, v in CONSTANT_FILTERS.items() if t in techniques},
                   {t: mean_force_along_path_N(rows, t) for t in techniques})


def _verdicts(results: Results) -> dict[str, tuple]:
    return {c.id: (c, c.check(results)) for c in CLAIMS}


def test_the_claims_are_those_of_experiments_md():
    assert IDS == [
        "time VAF vs IAF-L", "time VAF vs IAF-M", "time VAF vs IAF-H", "time spread", "energy (absolute work)",
        "energy (net work)", "error level", "error VAF vs IAF-L", "error VAF vs IAF-M", "path VAF", "path IAF",
        "damping settles at d_min", "damping stays at d_min", "damping while braking",
    ]


@pytest.mark.parametrize("claim_id", IDS)
def test_each_claim_holds_on_results_like_the_thesis(claim_id):
    claim, v = _verdicts(_results(AS_THESIS, SHAPE_AS_THESIS))[claim_id]
    assert v.status is Status.HOLDS and v.holds and v.claim == claim_id
    assert v.measured and claim.measured_text(v)


@pytest.mark.parametrize("claim_id", IDS)
def test_each_claim_fails_on_contrary_results(claim_id):
    claim, v = _verdicts(_results(CONTRARY, SHAPE_CONTRARY))[claim_id]
    assert v.status is Status.FAILS and not v.holds
    assert claim.explain(v)


@pytest.mark.parametrize("claim_id", IDS)
def test_each_claim_cannot_be_judged_without_a_released_vaf_trial(claim_id):
    rows = [r if r.technique != "VAF" else r._replace(end="timeout", reached=False) for r in AS_THESIS]
    _, v = _verdicts(_results(rows, None))[claim_id]
    assert v.status is Status.UNJUDGED and not v.holds and not v.measured


def test_a_claim_on_a_technique_the_campaign_lacks_cannot_be_judged_the_others_can():
    techniques = ("VAF", "IAF-L")
    verdicts = _verdicts(_results([r for r in AS_THESIS if r.technique in techniques], SHAPE_AS_THESIS, techniques))
    unjudged = {i for i, (_, v) in verdicts.items() if v.status is Status.UNJUDGED}
    assert unjudged == {"time VAF vs IAF-M", "time VAF vs IAF-H", "error VAF vs IAF-M", "path IAF"}
    assert verdicts["time VAF vs IAF-L"][1].holds and verdicts["energy (absolute work)"][1].holds


def test_verdicts_carry_the_measured_and_the_thesis_values():
    verdicts = _verdicts(_results(CONTRARY, SHAPE_CONTRARY))
    for claim in TIME_RATIOS:
        v = verdicts[claim.id][1]
        assert v.measured == {f"VAF/{claim.other}": pytest.approx(2.0)} and v.thesis == claim.thesis_ratio
    assert [c.thesis_ratio for c in TIME_RATIOS] == [1.05, 0.70, 0.30]
    assert verdicts["error level"][1].thesis == 10.0 and verdicts["error level"][1].measured["VAF"] == pytest.approx(20.0)
    assert verdicts["damping settles at d_min"][1].thesis == 0.30
    assert verdicts["damping stays at d_min"][1].thesis == 0.55
    assert verdicts["time spread"][1].measured == {"VAF": pytest.approx(5.0), "IAF-L": pytest.approx(0.5)}
    assert verdicts["path VAF"][1].thesis == "VAF shortest"


# (measured, thesis) that each failed claim's explanation must mention
MENTIONS = {
    "time VAF vs IAF-L": ("VAF/IAF-L 2.00", "thesis 1.05"),
    "time VAF vs IAF-M": ("VAF/IAF-M 2.00", "thesis 0.70"),
    "time VAF vs IAF-H": ("VAF/IAF-H 2.00", "thesis 0.30"),
    "time spread": ("IQR VAF 5.00 s vs IAF-L 0.50 s", "thesis: VAF's spread smaller than IAF-L's"),
    "energy (absolute work)": ("changes by 2.00x from IAF-L to IAF-H", "The thesis found energy rising steeply with damping"),
    "energy (net work)": ("changes by 2.00x from IAF-L to IAF-H", "The thesis found energy rising steeply with damping"),
    "error level": ("VAF 20.0 mm", "thesis: under 10 mm on average"),
    "error VAF vs IAF-L": ("IAF-L 10.0 mm", "VAF more precise than IAF-L"),
    "error VAF vs IAF-M": ("IAF-M 5.0 mm", "about equal to IAF-M"),
    "path VAF": ("115 % of IAF-L's", "thesis: VAF shortest"),
    "path IAF": ("IAF-L 1.300 m, IAF-M 1.200 m, IAF-H 1.100 m", "the thesis explains its longer paths at higher inertia"),
    "damping settles at d_min": ("at 70 % of t/T", "thesis ≈ 30 %"),
    "damping stays at d_min": ("for 10 % of t/T", "thesis ≈ 55 %"),
    "damping while braking": ("peaks at 20 % of the way to d_max", "thesis: nearly d_max"),
}


@pytest.mark.parametrize("claim_id", IDS)
def test_each_explanation_mentions_the_measured_and_the_thesis_value(claim_id):
    claim, v = _verdicts(_results(CONTRARY, SHAPE_CONTRARY))[claim_id]
    text = claim.explain(v)
    for expected in MENTIONS[claim_id]:
        assert expected in text, (expected, text)


def test_the_vaf_vs_iaf_l_time_has_its_own_paragraph_besides_the_shared_one():
    claim, v = _verdicts(_results(CONTRARY, SHAPE_CONTRARY))["time VAF vs IAF-L"]
    first, second = claim.explain(v).splitlines()
    assert first.startswith("Completion time.") and "IAF-H/IAF-L 1.00 (thesis 3.50)" in first
    assert second.startswith("VAF vs IAF-L time: VAF takes +100 % against IAF-L (thesis +5 %)")
    assert "300 N·s/m (IAF-L: 100)" in second and "slower the VAF" in second


def test_the_summary_rows_are_the_judged_claims():
    cfg = CampaignConfig()
    by = {s.technique: s for s in summarise(CONTRARY, TECHNIQUES)}
    rows = thesis_claims(by, SHAPE_CONTRARY, CONTRARY, cfg)
    assert [r.topic for r in rows] == IDS and not any(r.agrees for r in rows)
    assert rows[0].measured == "2.00 (+100 %)" and rows[0].thesis == "VAF/IAF-L ≈ 1.05 (+5 %)"
    paragraphs = [p for r in rows for p in r.why.splitlines()]
    assert sum(p.startswith("Completion time.") for p in paragraphs) == 3  # shared by the three time ratios
    assert len(set(paragraphs)) == 8  # time, VAF vs IAF-L, spread, energy, error, path VAF, path IAF, damping
    holding = thesis_claims({s.technique: s for s in summarise(AS_THESIS, TECHNIQUES)}, SHAPE_AS_THESIS, AS_THESIS, cfg)
    assert [r.topic for r in holding] == IDS and all(r.agrees and r.why == "" for r in holding)


def test_summary_md_shows_each_explanation_once_in_the_claims_order():
    cfg = CampaignConfig()
    t_norm = np.linspace(0.0, 1.0, PROFILE_POINTS)
    d_max = np.full(PROFILE_POINTS, cfg.controller("VAF").vaf.d_max_Ns_per_m)  # never at d_min
    profiles = [DampingProfile(t, t_norm, d_max, d_max, d_max, 2) for t in TECHNIQUES]
    text = render_summary(cfg, CONTRARY, profiles)
    why = text[text.index("## Where and why they differ"):text.index("## Not reproduced")]
    starts = ["- Completion time.", "- VAF vs IAF-L time:", "- Time spread.", "- Energy.", "- Positioning error",
              "- Path length.", "- Path length with constant filters", "- Damping profile."]
    assert [why.count(s) for s in starts] == [1] * len(starts)
    assert [why.index(s) for s in starts] == sorted(why.index(s) for s in starts)
    assert "| damping settles at d_min | after ≈ 30 % of t/T | at nan % of t/T | no |" in text
    assert TOLERANCES in text


def _records(node):
    """The thesis table's records (the NamedTuples with a `source`), with their dotted names."""
    if hasattr(node, "source"):
        yield "", node
        return
    for name, child in node._asdict().items():
        for sub, record in _records(child):
            yield f"{name}.{sub}".rstrip("."), record


def test_every_thesis_number_is_finite_and_has_its_source():
    records = dict(_records(THESIS))
    assert len(records) == 6
    for name, record in records.items():
        numbers = [v for f, v in record._asdict().items() if f != "source"]
        assert numbers and all(isinstance(x, (int, float)) and math.isfinite(x) for x in numbers), name
        assert isinstance(record.source, str) and re.match(r"sec\. 4\.\d(\.\d)?[,:]", record.source), name


@pytest.mark.skipif(not THESIS_TEXT.exists(), reason="the thesis text is not beside the repository")
def test_every_quoted_source_is_in_the_thesis_text():
    text = THESIS_TEXT.read_text(encoding="utf-8").replace("**", "")
    for name, record in _records(THESIS):
        quoted = re.findall(r"'([^']+)'", record.source)
        assert quoted, name
        for piece in (p.strip() for q in quoted for p in q.split("[...]")):
            assert piece in text, (name, piece)


def test_no_module_but_thesis_py_defines_a_thesis_constant():
    pattern = re.compile(r"^(?:[A-Za-z_]\w*\s*,\s*)*THESIS_\w*\s*[:=,]", re.MULTILINE)
    offenders = [
        f"{p.relative_to(REPO)}:{text[:m.start()].count(chr(10)) + 1}"
        for p in sorted((REPO / "experiments").rglob("*.py"))
        if p.name != "thesis.py" or p.parent != REPO / "experiments"
        for text in [p.read_text(encoding="utf-8")]
        for m in pattern.finditer(text)
    ]
    assert offenders == []
