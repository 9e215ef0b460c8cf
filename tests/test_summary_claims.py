"""The thesis's numbers (experiments/thesis.py) and its claims on the known-goal campaign (experiments/known_goal/claims.py)."""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from experiments.known_goal.claims import (BELOW_1, CLAIMS, RATIO_TOL, RULES, TIME_RATIOS, ErrorBelowIafL, ErrorLevel,
                                           FeatureIntervals, Interval, Results, Status, TimeRatio, Verdict,
                                           _iqr_rows, _padded, _variance_share, _variance_shares,
                                           inconclusive_text)
from experiments.known_goal.config import CampaignConfig
from experiments.known_goal.metrics import PROFILE_POINTS
from experiments.known_goal.summary import (DampingShape, damping_profiles, damping_shape, damping_shape_intervals,
                                            mean_force_along_path_N, render_summary, summarise, thesis_claims)
from experiments.known_goal.tables import DampingProfile, TrialRow, TrialSeries
from experiments.known_goal.trials import TECHNIQUES, TrialKey
from experiments.thesis import THESIS

REPO = Path(__file__).resolve().parents[1]
THESIS_TEXT = REPO.parent / "shared" / "seeds" / "goal-driven-variable-admittance-thesis.txt"
CONSTANT_FILTERS = {"IAF-L": (10.0, 100.0), "IAF-M": (25.0, 250.0), "IAF-H": (40.0, 400.0)}
IDS = [c.id for c in CLAIMS]


def _rows(spec: dict[str, tuple[tuple[float, ...], float, float, float]], end: str = "released") -> list[TrialRow]:
    """One trial per volunteer (volunteer i: the i-th time) per technique: (times [s], error [m], path [m], effort) of
    each technique, the effort being every effort measure's value (work [J], impulse [N·s], force² integral [N²·s])."""
    return [
        TrialRow(v, t, 0, 0, 0, time_s, err_m, path_m, effort, effort, end == "released", end, "", (),
                 impulse_Ns=effort, force_sq_integral_N2s=effort)
        for t, (times, err_m, path_m, effort) in spec.items()
        for v, time_s in enumerate(times)
    ]


# Every claim of the thesis holds: times 1.05 / 0.70 / 0.30, VAF's spread smaller than IAF-L's, IAF-L < VAF < IAF-M
# < IAF-H in effort with VAF/IAF-M 0.5 and VAF/IAF-H 0.2 (the perceived effort), errors under 10 mm with VAF below
# IAF-L and about IAF-M's, VAF's path the shortest and the constant filters' growing with inertia.
AS_THESIS = _rows({"VAF": ((10.4, 10.6), 0.0040, 1.0, 19.0), "IAF-L": ((9.5, 10.5), 0.0060, 1.1, 18.0),
                   "IAF-M": ((14.0, 16.0), 0.0042, 1.2, 38.0), "IAF-H": ((34.0, 36.0), 0.0070, 1.3, 95.0)})
SHAPE_AS_THESIS = DampingShape(t_settle=0.30, settled_share=0.55, share_at_min=0.6, end_peak_fraction=0.9, mean_Ns_per_m=150.0)
# Every claim fails: VAF twice as slow as every filter and more spread, lowest effort, a 20 mm error, the longest path,
# the constant filters' paths shortening with inertia, a damping profile unlike the thesis's.
CONTRARY = _rows({"VAF": ((15.0, 25.0), 0.020, 1.5, 10.0), "IAF-L": ((9.5, 10.5), 0.010, 1.3, 20.0),
                  "IAF-M": ((9.5, 10.5), 0.005, 1.2, 30.0), "IAF-H": ((9.5, 10.5), 0.005, 1.1, 40.0)})
SHAPE_CONTRARY = DampingShape(t_settle=0.70, settled_share=0.10, share_at_min=0.2, end_peak_fraction=0.2, mean_Ns_per_m=300.0)


def _exact(shape: DampingShape | None, n_volunteers: int = 2) -> FeatureIntervals | None:
    """Intervals of zero width at the features of `shape` (as if every volunteer had the same profile)."""
    return None if shape is None else FeatureIntervals(n_volunteers, {f: (v, v) for f, v in shape._asdict().items()})


def _results(rows: list[TrialRow], shape: DampingShape | None, techniques=TECHNIQUES) -> Results:
    by = {s.technique: s for s in summarise(rows, techniques)}
    return Results(by, shape, rows, {t: v for t, v in CONSTANT_FILTERS.items() if t in techniques},
                   {t: mean_force_along_path_N(rows, t) for t in techniques}, _exact(shape))


def _verdicts(results: Results) -> dict[str, tuple]:
    return {c.id: (c, c.check(results)) for c in CLAIMS}


def test_the_claims_are_those_of_experiments_md():
    assert IDS == [
        "time VAF vs IAF-L", "time VAF vs IAF-M", "time VAF vs IAF-H", "time spread",
        "energy (absolute work)", "perceived effort, proxy absolute work", "energy (net work)",
        "perceived effort, proxy net work", "energy (impulse)", "perceived effort, proxy impulse",
        "energy (force² integral)", "perceived effort, proxy force² integral",
        "error level", "error VAF vs IAF-L", "error VAF vs IAF-M", "path VAF", "path IAF",
        "damping settles at d_min", "damping stays at d_min", "damping while braking",
    ]


@pytest.mark.parametrize("claim_id", IDS)
def test_each_claim_holds_on_results_like_the_thesis(claim_id):
    claim, v = _verdicts(_results(AS_THESIS, SHAPE_AS_THESIS))[claim_id]
    assert v.status is Status.HOLDS and v.holds and v.claim == claim_id
    assert v.measured and claim.measured_text(v)
    assert v.interval and all(iv.status is Status.HOLDS and iv.n_volunteers == 2 for iv in v.interval.values())
    assert set(v.interval) <= set(v.measured)  # every interval beside its point value


@pytest.mark.parametrize("claim_id", IDS)
def test_each_claim_fails_on_contrary_results(claim_id):
    claim, v = _verdicts(_results(CONTRARY, SHAPE_CONTRARY))[claim_id]
    assert v.status is Status.FAILS and not v.holds
    assert any(iv.status is Status.FAILS for iv in v.interval.values())
    assert claim.explain(v) and claim.why(v) == claim.explain(v)  # no inconclusive line for a failed claim


@pytest.mark.parametrize("claim_id", IDS)
def test_each_claim_cannot_be_judged_without_a_released_vaf_trial(claim_id):
    rows = [r if r.technique != "VAF" else r._replace(end="timeout", reached=False) for r in AS_THESIS]
    _, v = _verdicts(_results(rows, None))[claim_id]
    assert v.status is Status.UNJUDGED and not v.holds and not v.measured and not v.interval


@pytest.mark.parametrize("claim_id", IDS)
def test_each_claim_cannot_be_judged_on_one_volunteer(claim_id):
    rows = [r for r in AS_THESIS if r.volunteer == 0]  # no interval from one volunteer
    results = _results(rows, SHAPE_AS_THESIS)._replace(shape_intervals=None)  # and no per-trial damping series
    assert _verdicts(results)[claim_id][1].status is Status.UNJUDGED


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
        # volunteer 0: 15 / 9.5, volunteer 1: 25 / 10.5; a resample of both gives 20 / 10
        iv = v.interval[f"VAF/{claim.other}"]
        assert (iv.lo, iv.hi) == pytest.approx((15 / 9.5, 25 / 10.5)) and iv.n_volunteers == 2
        assert iv.holds_in == pytest.approx((claim.thesis_ratio - RATIO_TOL, claim.thesis_ratio + RATIO_TOL))
    assert [c.thesis_ratio for c in TIME_RATIOS] == [1.05, 0.70, 0.30]
    assert verdicts["error level"][1].thesis == 10.0 and verdicts["error level"][1].measured["VAF"] == pytest.approx(20.0)
    assert verdicts["damping settles at d_min"][1].thesis == 0.30
    assert verdicts["damping stays at d_min"][1].thesis == 0.55
    assert verdicts["time spread"][1].measured == {"VAF": pytest.approx(5.0), "IAF-L": pytest.approx(0.5),
                                                   "VAF/IAF-L": pytest.approx(10.0)}
    assert verdicts["path VAF"][1].thesis == "VAF shortest"


# (measured, thesis) that each failed claim's explanation must mention
MENTIONS = {
    "time VAF vs IAF-L": ("VAF/IAF-L 2.00", "thesis 1.05"),
    "time VAF vs IAF-M": ("VAF/IAF-M 2.00", "thesis 0.70"),
    "time VAF vs IAF-H": ("VAF/IAF-H 2.00", "thesis 0.30"),
    "time spread": ("IQR VAF 5.00 s vs IAF-L 0.50 s", "thesis: VAF's spread smaller than IAF-L's"),
    **{f"energy ({m})": ("changes by 2.00x from IAF-L to IAF-H", "The thesis found energy rising steeply with damping")
       for m in ("absolute work", "net work", "impulse", "force² integral")},
    **{f"perceived effort, proxy {m}": ("absolute work 0.33 and 0.25", "perceived effort (questionnaire, fig. 4.12)")
       for m in ("absolute work", "net work", "impulse", "force² integral")},
    "error level": ("VAF 20.0 mm", "thesis: under 10 mm on average"),
    "error VAF vs IAF-L": ("IAF-L 10.0 mm", "VAF more precise than IAF-L"),
    "error VAF vs IAF-M": ("IAF-M 5.0 mm", "about equal to IAF-M"),
    "path VAF": ("115 % of IAF-L's", "thesis: VAF shortest"),
    "path IAF": ("IAF-L 1.300 m, IAF-M 1.200 m, IAF-H 1.100 m", "the thesis explains its longer paths at higher inertia"),
    "damping settles at d_min": ("at 70 % [70, 70 %] of t/T", "thesis ≈ 30 %"),
    "damping stays at d_min": ("for 10 % [10, 10 %] of t/T", "thesis ≈ 55 %"),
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
    rows = thesis_claims(by, SHAPE_CONTRARY, CONTRARY, cfg, _exact(SHAPE_CONTRARY))
    assert [r.topic for r in rows] == IDS and all(r.status is Status.FAILS and r.n_volunteers == "2" for r in rows)
    assert rows[0].measured == "2.00 [1.58, 2.38] (+100 %), p_Holm 1" and rows[0].thesis == "VAF/IAF-L ≈ 1.05 (+5 %)"
    paragraphs = [p for r in rows for p in r.why.splitlines()]
    assert sum(p.startswith("Completion time.") for p in paragraphs) == 3  # shared by the three time ratios
    assert sum(p.startswith("Perceived effort (proxy).") for p in paragraphs) == 4  # shared by the four measures
    assert len(set(paragraphs)) == 9  # time, VAF vs IAF-L, spread, energy, perceived, error, path VAF, path IAF, damping
    holding = thesis_claims({s.technique: s for s in summarise(AS_THESIS, TECHNIQUES)}, SHAPE_AS_THESIS, AS_THESIS, cfg,
                            _exact(SHAPE_AS_THESIS))
    assert [r.topic for r in holding] == IDS and all(r.status is Status.HOLDS and r.why == "" for r in holding)
    unjudged = thesis_claims({s.technique: s for s in summarise(AS_THESIS, TECHNIQUES)}, SHAPE_AS_THESIS, AS_THESIS, cfg)
    assert [r.topic for r in unjudged] == IDS[:-3]  # without their intervals the damping claims are not judged


def test_summary_md_shows_each_explanation_once_in_the_claims_order():
    cfg = CampaignConfig()
    t_norm = np.linspace(0.0, 1.0, PROFILE_POINTS)
    d_max = np.full(PROFILE_POINTS, cfg.controller("VAF").vaf.d_max_Ns_per_m)  # never at d_min
    profiles = [DampingProfile(t, t_norm, d_max, d_max, d_max, 2) for t in TECHNIQUES]
    series = [TrialSeries(r.key, d_max, np.zeros((PROFILE_POINTS, 2))) for r in CONTRARY]
    text = render_summary(cfg, CONTRARY, profiles, series)
    why = text[text.index("## Where and why they differ"):text.index("## Not reproduced")]
    starts = ["- Completion time.", "- VAF vs IAF-L time:", "- Time spread.", "- Energy.", "- Perceived effort (proxy).",
              "- Positioning error", "- Path length.", "- Path length with constant filters", "- Damping profile."]
    assert [why.count(s) for s in starts] == [1] * len(starts)
    assert [why.index(s) for s in starts] == sorted(why.index(s) for s in starts)
    assert "| damping settles at d_min | after ≈ 30 % of t/T | never [100, 100 %] of t/T | 2 | does not hold |" in text
    assert "| damping while braking | mean nearly reaches d_max at the goal | peak 100 % [100, 100 %] of the way" in text
    assert RULES in text
    without_series = render_summary(cfg, CONTRARY, profiles)
    assert "| time spread |" in without_series and "| damping settles at d_min |" not in without_series


# --- the verdict rules on volunteers where the answer is known in closed form ----------------------------


def _paired_rows(field: str, values: dict[str, list[float]]) -> list[TrialRow]:
    """One released trial per volunteer and technique, `field` set to the volunteer's value (the rest arbitrary)."""
    rows = []
    for t, per_volunteer in values.items():
        for v, x in enumerate(per_volunteer):
            row = TrialRow(v, t, 0, 0, 0, 10.0, 0.005, 1.0, 20.0, 20.0, True, "released", "", ())
            rows.append(row._replace(**{field: x}))
    return rows


def _check(claim, rows: list[TrialRow]):
    techniques = tuple(dict.fromkeys(r.technique for r in rows))
    return claim.check(_results(rows, None, techniques))


def test_a_vaf_at_exactly_half_of_iaf_m_holds_for_the_ratio_half_and_fails_for_another():
    iaf_m = [12.0, 15.0, 17.5, 20.0, 22.0, 30.0]
    rows = _paired_rows("completion_time_s", {"VAF": [0.5 * x for x in iaf_m], "IAF-M": iaf_m})
    half = _check(TimeRatio("IAF-M", 0.5), rows)
    iv = half.interval["VAF/IAF-M"]
    assert (iv.lo, iv.hi) == (0.5, 0.5) and iv.n_volunteers == 6  # every resample has the same ratio
    assert half.status is Status.HOLDS and half.measured["VAF/IAF-M"] == 0.5
    assert iv.p_holm == pytest.approx(2.0 / 2**6)  # all 6 differences negative: the exact two-sided Wilcoxon p
    assert _check(TimeRatio("IAF-M", 0.8), rows).status is Status.FAILS


def test_a_noisy_ratio_whose_interval_spans_the_band_edge_is_inconclusive():
    rng = np.random.default_rng(5)
    iaf_m = rng.uniform(12.0, 20.0, 8)
    vaf = 0.6 * iaf_m * np.exp(rng.normal(0.0, 0.25, 8))  # around the upper edge 0.6 of the band 0.5 ± 0.1
    claim = TimeRatio("IAF-M", 0.5)
    v = _check(claim, _paired_rows("completion_time_s", {"VAF": list(vaf), "IAF-M": list(iaf_m)}))
    iv = v.interval["VAF/IAF-M"]
    assert iv.lo < 0.6 < iv.hi and iv.hi - iv.lo > 0.1
    assert v.status is Status.INCONCLUSIVE and not v.holds
    why = claim.why(v)
    assert why.splitlines()[0].startswith("time VAF vs IAF-M is inconclusive with 8 volunteers: VAF/IAF-M")
    assert "overlaps 0.6" in why and "volunteers the interval would lie on that side" in why


def test_an_inconclusive_claim_says_what_it_overlaps_and_how_many_volunteers_would_settle_it():
    def text(point: float, iv: Interval) -> str:
        return inconclusive_text(Verdict("c", Status.INCONCLUSIVE, {"a/b": point}, {"a/b": iv}, "", _results(AS_THESIS, None)))

    # the edge toward the bound is 0.2 from the point, the bound 0.1: the half-width must halve, n x 2^2
    assert text(0.5, Interval(0.3, 0.7, 5, (-math.inf, 0.6))) == (
        "c is inconclusive with 5 volunteers: a/b 0.50 [0.30, 0.70] overlaps 0.6; its point value supports the claim, "
        "and with about 20 volunteers the interval would lie on that side.")
    assert "its point value lies on the boundary" in text(0.6, Interval(0.3, 0.7, 5, (-math.inf, 0.6)))
    assert "contradicts the claim, and with more than 1000 volunteers" in text(1.01, Interval(0.3, 1.7, 5, BELOW_1))


def test_an_ordering_with_half_the_volunteers_each_way_is_inconclusive():
    iaf_l = [0.005] * 8
    vaf = [0.0025, 0.010] * 4  # half twice as precise, half half as precise
    v = _check(ErrorBelowIafL(), _paired_rows("position_error_m", {"VAF": vaf, "IAF-L": iaf_l}))
    iv = v.interval["VAF/IAF-L"]
    assert iv.lo < 1.0 < iv.hi and iv.holds_in == (-math.inf, 1.0)
    assert v.status is Status.INCONCLUSIVE and iv.p_holm > 0.05
    consistent = _check(ErrorBelowIafL(), _paired_rows("position_error_m", {"VAF": [0.0025] * 8, "IAF-L": iaf_l}))
    assert consistent.status is Status.HOLDS  # every volunteer twice as precise: the interval is [0.5, 0.5]
    reversed_ = _check(ErrorBelowIafL(), _paired_rows("position_error_m", {"VAF": [0.010] * 8, "IAF-L": iaf_l}))
    assert reversed_.status is Status.FAILS


@pytest.mark.parametrize(("errors_mm", "status"), [
    ([4.0, 5.0, 6.0, 5.5, 4.5], Status.HOLDS),  # the interval of the mean lies below 10 mm
    ([14.0, 15.0, 16.0, 15.5, 14.5], Status.FAILS),  # above it
    ([2.0, 18.0, 3.0, 17.0, 10.0], Status.INCONCLUSIVE),  # mean 10 mm: the interval spans the bound
])
def test_the_error_bound_is_judged_on_the_interval_of_the_mean_over_volunteers(errors_mm, status):
    v = _check(ErrorLevel(), _paired_rows("position_error_m", {"VAF": [e / 1000 for e in errors_mm]}))
    iv = v.interval["VAF"]
    assert iv.lo <= v.measured["VAF"] <= iv.hi and v.measured["VAF"] == pytest.approx(np.mean(errors_mm))
    assert v.status is status and iv.n_volunteers == 5


def _rule(lo: float, hi: float, band: tuple[float, float]) -> Status:
    """The documented rule, written out: inside the band holds, entirely outside fails, across an edge inconclusive."""
    if band[0] < lo and hi < band[1]:
        return Status.HOLDS
    if hi < band[0] or lo > band[1]:
        return Status.FAILS
    return Status.INCONCLUSIVE


@settings(max_examples=30, deadline=None)
@given(st.lists(st.tuples(st.floats(5.0, 50.0), st.floats(0.3, 1.5)), min_size=3, max_size=10), st.floats(0.2, 3.0))
def test_scaling_every_vaf_time_scales_the_interval_and_the_verdict_follows_it(volunteers, factor):
    iaf_m = [t for t, _ in volunteers]
    vaf = [t * r for t, r in volunteers]
    claim = TimeRatio("IAF-M", 0.7)
    before = _check(claim, _paired_rows("completion_time_s", {"VAF": vaf, "IAF-M": iaf_m}))
    after = _check(claim, _paired_rows("completion_time_s", {"VAF": [factor * t for t in vaf], "IAF-M": iaf_m}))
    (lo, hi), (lo_k, hi_k) = ((v.interval["VAF/IAF-M"].lo, v.interval["VAF/IAF-M"].hi) for v in (before, after))
    assert lo_k == pytest.approx(factor * lo, rel=1e-9) and hi_k == pytest.approx(factor * hi, rel=1e-9)
    assert after.measured["VAF/IAF-M"] == pytest.approx(factor * before.measured["VAF/IAF-M"], rel=1e-9)
    band = (0.7 - RATIO_TOL, 0.7 + RATIO_TOL)
    assert before.status is _rule(lo, hi, band) and after.status is _rule(lo_k, hi_k, band)


@given(st.lists(st.lists(st.floats(-100.0, 100.0), min_size=1, max_size=9), min_size=1, max_size=6))
def test_the_row_wise_interquartile_range_is_numpys_on_each_rows_finite_values(rows):
    padded = _padded(rows)
    expected = [np.percentile(r, 75) - np.percentile(r, 25) for r in rows]
    assert _iqr_rows(padded) == pytest.approx(expected, abs=1e-9)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.lists(st.floats(-50.0, 50.0), min_size=1, max_size=6), min_size=2, max_size=6),
       st.integers(0, 2**32 - 1))
def test_the_resampled_variance_shares_are_each_resamples_own(groups, seed):
    idx = np.random.default_rng(seed).integers(0, len(groups), size=(40, len(groups)))
    expected = np.array([_variance_share([groups[i] for i in row]) for row in idx])
    got = _variance_shares(groups, idx)
    finite = np.isfinite(expected) & (np.abs(expected) < 1e6)  # (a var of ~1e-30 from rounding makes huge shares)
    assert got[finite] == pytest.approx(expected[finite], rel=1e-9, abs=1e-12)
    assert np.all(np.isnan(got[np.isnan(expected)]))


def test_the_variance_share_is_one_when_only_the_volunteer_varies_and_zero_when_only_repetitions_do():
    between_only = [[1.0, 1.0], [3.0, 3.0, 3.0], [6.0, 6.0]]
    within_only = [[1.0, 3.0], [0.0, 2.0, 4.0], [2.0]]
    idx = np.array([[0, 1, 2], [2, 1, 1], [0, 0, 0]])  # the last picks one group thrice: no variance between
    assert _variance_shares(between_only, idx)[:2] == pytest.approx([1.0, 1.0], abs=1e-12)
    assert _variance_shares(within_only, idx[:1]) == pytest.approx([0.0], abs=1e-12)
    assert np.isnan(_variance_shares(between_only, idx)[2])  # one value repeated: no variance at all
    assert np.isnan(_variance_shares([[1.0], [2.0]], np.array([[0, 1]])))[0]  # no repetitions


def _thesis_like_profile(settle: float) -> np.ndarray:
    """High while going around, d_min from t/T = `settle` to 0.85, braking to d_max at the end (d 100 .. 400)."""
    t = np.linspace(0.0, 1.0, PROFILE_POINTS)
    return np.where(t < settle - 0.005, 300.0, np.where(t < 0.845, 100.0, 400.0))


def test_damping_intervals_resample_volunteers_with_their_trials():
    same = [TrialSeries(TrialKey(v, "VAF", rep), _thesis_like_profile(0.30), np.zeros((PROFILE_POINTS, 2)))
            for v in range(4) for rep in range(2)]
    rows = [TrialRow(s.key.volunteer, "VAF", s.key.rep, 0, 0, 10.0, 0.005, 1.0, 20.0, 20.0, True, "released", "", ())
            for s in same]
    ci = damping_shape_intervals(rows, same, 100.0, 400.0)
    shape = damping_shape(damping_profiles(rows, same, ("VAF",))[0], 100.0, 400.0)
    assert ci.n_volunteers == 4 and ci.bounds == {f: pytest.approx((v, v)) for f, v in shape._asdict().items()}
    verdicts = {c.id: c.check(Results({}, shape, rows, {}, {}, ci)) for c in CLAIMS[-3:]}
    assert all(v.status is Status.HOLDS for v in verdicts.values())  # settles at 30 %, stays 55 %, peaks at d_max
    # half the volunteers settle late: the resampled mean profiles settle anywhere between
    late = [s._replace(d_xy_Ns_per_m=_thesis_like_profile(0.60)) if s.key.volunteer % 2 else s for s in same]
    lo, hi = damping_shape_intervals(rows, late, 100.0, 400.0).bounds["t_settle"]
    assert 0.295 <= lo < hi <= 0.605
    assert damping_shape_intervals(rows[:2], same[:2], 100.0, 400.0) is None  # one volunteer: no interval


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
    assert len(records) == 8
    for name, record in records.items():
        values = [v for f, v in record._asdict().items() if f != "source"]
        numbers = [x for x in values if not isinstance(x, tuple)]
        orders = [x for x in values if isinstance(x, tuple)]  # a statement without a number: techniques in order
        assert values and all(isinstance(x, (int, float)) and math.isfinite(x) for x in numbers), name
        assert all(x and set(x) <= set(TECHNIQUES) for x in orders), name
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
