"""The thesis's claims on the known-goal campaign (EXPERIMENTS.md sec. 2), one object each: its check and its explanation.

`claim.check(results)` judges the claim on one campaign and returns a `Verdict`: it holds, it does not hold, it is
inconclusive, or it cannot be judged (a technique it compares is not in the campaign or has no released trial; fewer
than 2 volunteers to resample; no per-trial damping series). The verdict carries the measured point values, the 95 %
intervals over volunteers it rests on (`Interval`: bounds, volunteers, the range of the value where the claim holds,
the Holm-corrected Wilcoxon p of a paired ratio), the thesis's value (its statement where the thesis gives no number)
and the results it was judged on. `claim.explain(verdict)` is the text summary.md gives for a claim that does not
hold or is inconclusive, generated from those numbers: one paragraph a line, "" when there is nothing to add. Claims
with one cause share one paragraph (the three time ratios, the three positioning-error claims, the energy orders, the
perceived-effort proxies, the three damping features); summary.md shows it once. `claim.why(verdict)` puts first, for
an inconclusive verdict, which interval overlaps which boundary and about how many volunteers would settle it.

A verdict comes from intervals, never from point values. Each interval is a 95 % percentile bootstrap over volunteers
(experiments/paired_stats.py: each volunteer's released repetitions averaged, volunteers resampled with replacement,
pairs kept together, 10 000 resamples, fixed seeds, so a summary is reproducible), and each comes with the open range
of its value that supports the claim. An interval strictly inside that range supports the claim, one entirely outside
it contradicts the claim, one that overlaps a boundary of it is inconclusive; a claim holds when all its intervals
support it, does not hold when one contradicts it, and is inconclusive otherwise. By claim type:
- a ratio the thesis gives, r (the times of fig. 4.6): the ratio of the medians of the volunteer means VAF / IAF-x
  within (r - RATIO_TOL, r + RATIO_TOL);
- an ordering a < b (VAF more precise, paths, the energy order): the ratio a / b below 1, so an interval that
  contains 1 is inconclusive; an order of several techniques rests on each neighbour pair (the VAF in the numerator,
  as in summary.md's paired statistics). The Holm-corrected Wilcoxon signed-rank p is reported beside it and does not
  enter the verdict: the interval is the one criterion of every claim type (and with 5 volunteers the signed-rank
  test cannot go below p = 0.0625, however consistent they are);
- 'about equal' (error VAF vs IAF-M): the ratio within (1 / ABOUT_EQUAL_FACTOR, ABOUT_EQUAL_FACTOR);
- a bound on a mean (every technique's error under 10 mm): the interval of the mean of the volunteer means below it;
- the time spread: the ratio of the interquartile ranges of the trials, VAF / IAF-L, recomputed on each resample of
  volunteers (each with all its trials), below 1; its explanation gives the between-volunteer share of the variance
  with its interval from the same resampling;
- the damping-profile features (DampingShape): recomputed from the mean VAF profile of each resample of volunteers
  (each with all its released trials' series; summary.damping_shape_intervals; a resample whose mean never reaches
  d_min counts as settling at t/T = 1), the times within ± DAMPING_TIME_TOL of the thesis's, the braking peak above
  BRAKING_PEAK_MIN.
The thesis never defines its energy and its fig. 4.7 states only an order, so the order is judged on each of the four
effort measures of trials.csv (EFFORT_MEASURES), one verdict each. Its 0.5 and 0.2 (VAF vs IAF-M and IAF-H) are the
questionnaire's perceived effort (fig. 4.12): each measure gets its own 'perceived effort, proxy' claim against them
(ratios within ± RATIO_TOL, and VAF / IAF-L below the 'less than 20 % more' of the same paragraph), a proxy comparison
only, since effort perception is not modelled. The thesis's numbers and statements come from experiments/thesis.py.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from experiments import paired_stats
from experiments.thesis import THESIS

if TYPE_CHECKING:
    from experiments.known_goal.summary import DampingShape, TechniqueSummary
    from experiments.known_goal.tables import TrialRow
    from experiments.paired_stats import PairedComparison

IAFS = ("IAF-L", "IAF-M", "IAF-H")  # the constant filters, by increasing inertia
TIME, ERROR, PATH = "completion_time_s", "position_error_m", "path_length_m"
EFFORT_MEASURES = (  # (trials.csv column, name in summary.md, unit): the effort measures the energy order is judged on
    ("energy_abs_J", "absolute work", "J"),
    ("energy_net_J", "net work", "J"),
    ("impulse_Ns", "impulse", "N·s"),
    ("force_sq_integral_N2s", "force² integral", "N²·s"),
)
RATIO_TOL = 0.10  # a ratio the thesis gives (times; perceived effort) is met within ± this
DAMPING_TIME_TOL = 0.10  # a damping time is met within ± this share of t/T
ABOUT_EQUAL_FACTOR = 1.25  # 'about equal': a ratio within this factor either way
BRAKING_PEAK_MIN = 0.8  # 'nearly reaches d_max': more than this fraction of the way d_min -> d_max
VOLUNTEERS_ESTIMATE_MAX = 1000  # an inconclusive claim's estimate of the volunteers needed is shown up to this
BELOW_1 = (-math.inf, 1.0)  # an ordering a < b: the range of the ratio a / b that supports it
ABOVE_1 = (1.0, math.inf)  # b < a as the ratio a / b
RULES = (
    "Verdicts come from 95 % bootstrap intervals over volunteers (n: the volunteers they rest on; each volunteer's released "
    "repetitions averaged, volunteers resampled with replacement, fixed seeds), never from the point values. A claim holds "
    "when each of its intervals lies inside the range that supports it, does not hold when one lies entirely outside it, "
    "and is inconclusive when one overlaps a boundary of that range. Ratios VAF / IAF-x are of the medians of the "
    f"volunteer means: a ratio r of the thesis is met within (r − {RATIO_TOL:.2f}, r + {RATIO_TOL:.2f}); an ordering a < b "
    "needs the interval of a / b below 1 (one containing 1 is inconclusive; the Holm-corrected Wilcoxon p beside it is "
    f"reported, not judged on); 'about equal' means within a factor {ABOUT_EQUAL_FACTOR:g} either way; the error bound is "
    "judged on the interval of the mean over volunteers. The time spread (ratio of the interquartile ranges of the "
    "trials) and the damping features (of the mean VAF profile) are recomputed on every resample of volunteers with all "
    f"their trials: damping times within ±{DAMPING_TIME_TOL * 100:g} % of t/T, braking peak above "
    f"{BRAKING_PEAK_MIN * 100:g} % of the way to d_max. The thesis does not define its energy, so its fig. 4.7 order is "
    "judged on each effort measure; the 'perceived effort, proxy' rows judge each measure's ratios against the "
    "questionnaire's perceived-effort ratios (fig. 4.12) by the ratio rule above, as a proxy only: effort perception is not "
    "modelled. For an inconclusive claim the "
    "text below estimates how many volunteers would settle it if its point value and the spread between volunteers stayed "
    "as they are (the interval's half-width shrinking as 1/√n)."
)
_DAMPING = THESIS.damping
_ENERGY = THESIS.energy
_PERCEIVED = THESIS.perceived_effort
_ERROR_BOUND_MM = THESIS.position_error.mean_below_m * 1000.0


class Status(enum.Enum):
    HOLDS = "holds"
    FAILS = "does not hold"
    INCONCLUSIVE = "inconclusive"
    UNJUDGED = "cannot be judged"


class Interval(NamedTuple):
    """A measured value's 95 % interval over volunteers, and the open range of the value where the claim holds."""

    lo: float
    hi: float
    n_volunteers: int
    holds_in: tuple[float, float]  # ±inf for a one-sided claim: BELOW_1 for a < b as the ratio a / b
    p_holm: float = math.nan  # Holm-corrected Wilcoxon signed-rank p of a paired ratio (reported, not judged on)

    @property
    def status(self) -> Status:
        """HOLDS strictly inside `holds_in`, FAILS entirely outside it, INCONCLUSIVE across a boundary or not finite."""
        low, high = self.holds_in
        if low < self.lo and self.hi < high:
            return Status.HOLDS
        if self.hi < low or self.lo > high:
            return Status.FAILS
        return Status.INCONCLUSIVE

    def spanned(self) -> list[float]:
        """The finite boundaries of `holds_in` that lie within the interval."""
        return [b for b in self.holds_in if math.isfinite(b) and self.lo <= b <= self.hi]


def combined(intervals: Iterable[Interval]) -> Status:
    """A claim's status from its intervals: HOLDS when all support it, FAILS when one contradicts it, else INCONCLUSIVE."""
    statuses = {i.status for i in intervals}
    if Status.FAILS in statuses:
        return Status.FAILS
    return Status.HOLDS if statuses == {Status.HOLDS} else Status.INCONCLUSIVE


class FeatureIntervals(NamedTuple):
    """95 % intervals of the features of the VAF's mean damping profile, volunteers resampled with all their released
    trials' series (summary.damping_shape_intervals)."""

    n_volunteers: int
    bounds: Mapping[str, tuple[float, float]]  # DampingShape field -> (lo, hi)


class Results(NamedTuple):
    """What the claims are judged on: one campaign's statistics."""

    by: Mapping[str, TechniqueSummary]  # technique -> its statistics over the released trials
    shape: DampingShape | None  # features of the VAF's mean damping profile; None without one
    rows: Sequence[TrialRow]  # every trial (the volunteer means and intervals, the explanations)
    constant_filters: Mapping[str, tuple[float, float]]  # constant-parameter technique -> (m [kg], d [N·s/m])
    force_N: Mapping[str, float]  # technique -> average force along the path (absolute work / path length)
    shape_intervals: FeatureIntervals | None = None  # intervals of `shape`'s features; None without per-trial series

    def released(self, techniques: Sequence[str]) -> bool:
        """Every one of `techniques` is in the campaign with at least one released trial."""
        return all(t in self.by and self.by[t].n_released > 0 for t in techniques)

    def volunteer_means(self, field: str) -> dict[str, dict[int, float]]:
        """{technique: {volunteer: mean of `field` over its released trials}}, the unit of every interval."""
        return paired_stats.volunteer_means(self.rows, field, tuple(self.by))

    def volunteer_median(self, technique: str, field: str) -> float:
        """The median over volunteers of their means of `field`: the point value of the paired ratios."""
        values = list(self.volunteer_means(field)[technique].values())
        return float(np.median(values)) if values else math.nan

    def ratios(self, field: str, pairs: Sequence[tuple[str, str]]) -> dict[tuple[str, str], PairedComparison] | None:
        """The paired comparisons a / b of `field` (experiments/paired_stats.py); None when a pair has fewer than 2
        volunteers in common. A VAF pair's Holm correction is over the VAF against every other technique of the
        campaign, as in summary.md's paired statistics; the other pairs' over the other pairs asked for."""
        means = self.volunteer_means(field)
        found = {("VAF", c.other): c for c in paired_stats.compare(means, field, "VAF", [t for t in self.by if t != "VAF"])}
        rest = [c for a, b in pairs if a != "VAF" for c in paired_stats.compare(means, field, a, [b])]
        found |= {(c.technique, c.other): c._replace(p_holm=q) for c, q in zip(rest, paired_stats.holm([c.p for c in rest]))}
        return {p: found[p] for p in pairs} if all(p in found for p in pairs) else None

    def iaf(self) -> list[str]:
        """The constant filters of the campaign, by increasing inertia."""
        return [t for t in IAFS if t in self.by]

    def constant_iaf(self) -> list[str]:
        """The constant filters of the campaign whose (m, d) is known, by increasing inertia."""
        return [t for t in self.iaf() if t in self.constant_filters]


class Judged(NamedTuple):
    """What a claim measured: point values by name, and the intervals its verdict rests on (named as their values)."""

    measured: Mapping[str, float]
    interval: Mapping[str, Interval]


class Verdict(NamedTuple):
    claim: str  # the claim's id
    status: Status
    measured: Mapping[str, float]  # by name: a technique's value, a ratio ('VAF/IAF-M'), a DampingShape field
    interval: Mapping[str, Interval]  # the intervals the status comes from, named as their point values in `measured`
    thesis: float | str  # the thesis's value, or its statement where it gives no number
    results: Results  # what the claim was judged on (its explanation draws on them)

    @property
    def holds(self) -> bool:
        return self.status is Status.HOLDS


class Claim:
    """A thesis claim. A concrete claim sets `id` and `statement` (class attributes or properties)."""

    @property
    def id(self) -> str:
        """Its name in summary.md (the table's topic)."""
        raise NotImplementedError

    @property
    def statement(self) -> str:
        """The thesis's side of summary.md's table."""
        raise NotImplementedError

    @property
    def thesis(self) -> float | str:
        """The thesis's value; its statement where it gives no number."""
        return self.statement

    def check(self, results: Results) -> Verdict:
        judged = self.judge(results) if self.judgeable(results) else None
        if judged is None:
            return Verdict(self.id, Status.UNJUDGED, {}, {}, self.thesis, results)
        return Verdict(self.id, combined(judged.interval.values()), judged.measured, judged.interval, self.thesis, results)

    techniques: tuple[str, ...] = ("VAF",)  # the techniques it compares, unless they depend on the campaign

    def compares(self, results: Results) -> tuple[str, ...]:
        """The techniques it compares."""
        return self.techniques

    def judgeable(self, results: Results) -> bool:
        """Every technique it compares is in the campaign with a released trial."""
        return results.released(self.compares(results))

    def judge(self, results: Results) -> Judged | None:
        """The measured values and the intervals (only called when judgeable); None when no interval can be formed
        (fewer than 2 volunteers)."""
        raise NotImplementedError

    def measured_text(self, verdict: Verdict) -> str:
        """The measured side of summary.md's table: point values with their intervals."""
        raise NotImplementedError

    def explain(self, verdict: Verdict) -> str:
        raise NotImplementedError

    def why(self, verdict: Verdict) -> str:
        """summary.md's paragraphs for a verdict other than 'holds': first, when inconclusive, what its intervals
        overlap (a line of its own), then its explanation."""
        first = inconclusive_text(verdict) if verdict.status is Status.INCONCLUSIVE else ""
        return "\n".join(t for t in (first, self.explain(verdict)) if t)


def volunteers_text(verdict: Verdict) -> str:
    """The volunteers a verdict's intervals rest on: '5', or '4–5' when they differ; '' without an interval."""
    ns = sorted({i.n_volunteers for i in verdict.interval.values()})
    return "" if not ns else str(ns[0]) if len(ns) == 1 else f"{ns[0]}–{ns[-1]}"


def inconclusive_text(verdict: Verdict) -> str:
    """Which of an inconclusive verdict's intervals overlap which boundary, and about how many volunteers would put
    each on one side if the point value and the spread between volunteers stayed as they are (the half-width of the
    interval shrinks as 1/√n)."""
    parts = []
    for name, iv in verdict.interval.items():
        if iv.status is not Status.INCONCLUSIVE:
            continue
        point, bounds = verdict.measured[name], iv.spanned()
        text = f"{name} {_ci(point, iv)} overlaps " + (" and ".join(f"{b:.3g}" for b in bounds) if bounds else "its range")
        needed = [_volunteers_needed(point, iv, b) for b in bounds]
        side = "supports" if iv.holds_in[0] < point < iv.holds_in[1] else "contradicts"
        if needed and all(math.isfinite(n) for n in needed):
            n = max(needed)
            count = f"about {n:.0f}" if n <= VOLUNTEERS_ESTIMATE_MAX else f"more than {VOLUNTEERS_ESTIMATE_MAX}"
            text += f"; its point value {side} the claim, and with {count} volunteers the interval would lie on that side"
        elif any(point == b for b in bounds):
            text += "; its point value lies on the boundary, so more volunteers alone would not settle it"
        parts.append(text)
    return f"{verdict.claim} is inconclusive with {volunteers_text(verdict)} volunteers: {'; '.join(parts)}."


def _volunteers_needed(point: float, iv: Interval, boundary: float) -> float:
    """The volunteers at which the interval's edge toward `boundary` would reach it (half-width ∝ 1/√n); inf when the
    point value is on the boundary or not finite."""
    half = abs(point - (iv.lo if point > boundary else iv.hi))
    gap = abs(point - boundary)
    return math.ceil(iv.n_volunteers * (half / gap) ** 2) if gap > 0 and math.isfinite(half) else math.inf


def _ratios_judged(results: Results, field: str, expected: Mapping[tuple[str, str], tuple[float, float]]) -> Judged | None:
    """The ratios a / b of `field` (medians of the volunteer means), named 'a/b', each with its paired interval and
    the range `expected[(a, b)]` where the claim holds; None when a pair has fewer than 2 volunteers in common."""
    found = results.ratios(field, list(expected))
    if found is None:
        return None
    name = {pair: f"{pair[0]}/{pair[1]}" for pair in expected}
    return Judged(
        {name[p]: c.ratio for p, c in found.items()},
        {name[p]: Interval(*c.ratio_ci, c.n_volunteers, expected[p], c.p_holm) for p, c in found.items()},
    )


def _band(centre: float, tol: float) -> tuple[float, float]:
    return (centre - tol, centre + tol)


def _pct(ratio: float) -> str:
    """A ratio as a signed percentage change: 1.05 -> '+5 %'."""
    return f"{(ratio - 1.0) * 100:+.0f} %"


def _ci(point: float, iv: Interval, fmt: str = ".2f") -> str:
    """A point value with its interval: '1.03 [0.98, 1.09]'."""
    return f"{point:{fmt}} [{iv.lo:{fmt}}, {iv.hi:{fmt}}]"


def _ratio_text(verdict: Verdict, name: str, fmt: str = ".2f") -> str:
    """A named ratio with its interval and its Holm-corrected p: 'VAF/IAF-M 0.53 [0.46, 0.56], p_Holm 0.19'."""
    iv = verdict.interval[name]
    p = f", p_Holm {iv.p_holm:.2g}" if math.isfinite(iv.p_holm) else ""
    return f"{name} {_ci(verdict.measured[name], iv, fmt)}{p}"


def _listing(values: Mapping[str, float], fmt: str, unit: str) -> str:
    return ", ".join(f"{t} {v:{fmt}} {unit}" for t, v in values.items())


# --- completion time (fig. 4.6) ------------------------------------------------------------------


@dataclass(frozen=True)
class TimeRatio(Claim):
    """The VAF's completion time over a constant filter's (medians of the volunteer means), against the thesis's ratio."""

    other: str
    thesis_ratio: float

    @property
    def id(self) -> str:
        return f"time VAF vs {self.other}"

    @property
    def statement(self) -> str:
        return f"VAF/{self.other} ≈ {self.thesis_ratio:.2f} ({_pct(self.thesis_ratio)})"

    @property
    def thesis(self) -> float:
        return self.thesis_ratio

    def compares(self, results: Results) -> tuple[str, ...]:
        return ("VAF", self.other)

    def judge(self, results: Results) -> Judged | None:
        return _ratios_judged(results, TIME, {("VAF", self.other): _band(self.thesis_ratio, RATIO_TOL)})

    def measured_text(self, verdict: Verdict) -> str:
        name = f"VAF/{self.other}"
        iv, r = verdict.interval[name], verdict.measured[name]
        return f"{_ci(r, iv)} ({_pct(r)}), p_Holm {iv.p_holm:.2g}"

    def explain(self, verdict: Verdict) -> str:
        texts = [_completion_time_text(verdict.results)]
        if self.other == "IAF-L":
            texts.append(self._vaf_vs_iaf_l_text(verdict))
        return "\n".join(t for t in texts if t)

    def _vaf_vs_iaf_l_text(self, verdict: Verdict) -> str:
        res, shape = verdict.results, verdict.results.shape
        if shape is None:
            return ""
        r = verdict.measured["VAF/IAF-L"]
        slower = r > self.thesis_ratio
        d_iaf_l = res.constant_filters["IAF-L"][1] if "IAF-L" in res.constant_filters else math.nan
        return (
            f"VAF vs IAF-L time: VAF takes {_pct(r)} against IAF-L (thesis {_pct(self.thesis_ratio)}). VAF's mean damping averaged "
            f"over t/T is {shape.mean_Ns_per_m:.0f} N·s/m (IAF-L: {d_iaf_l:.0f}) and it is at d_min for "
            f"{shape.share_at_min * 100:.0f} % of t/T (thesis ≈ {_DAMPING.at_min_for_t_over_T * 100:.0f} %): the "
            f"{'more' if slower else 'less'} time the operator spends pushing off the easy axis, the "
            f"{'slower' if slower else 'faster'} the VAF is relative to IAF-L."
        )


_TIMES = THESIS.completion_time
TIME_RATIOS = (
    TimeRatio("IAF-L", _TIMES.vaf_over_iaf_l_ratio),
    TimeRatio("IAF-M", _TIMES.vaf_over_iaf_m_ratio),
    TimeRatio("IAF-H", _TIMES.vaf_over_iaf_h_ratio),
)


def _completion_time_text(res: Results) -> str:
    """The time ratios among the constant filters against the damping and the operator's force (any time ratio)."""
    iaf = res.constant_iaf()
    if len(iaf) < 2:
        return ""
    lo, hi = iaf[0], iaf[-1]
    time = {t: res.volunteer_median(t, TIME) for t in res.by}
    d = {t: res.constant_filters[t][1] for t in iaf}
    g = res.force_N[hi] / res.force_N[lo]
    thesis = {c.other: c.thesis_ratio for c in TIME_RATIOS}
    implied = {t: thesis["IAF-L"] / thesis[t] for t in IAFS}  # time / time(IAF-L) from the thesis's ratios
    vaf = ", ".join(f"VAF/{t} {time['VAF'] / time[t]:.2f} (thesis {thesis[t]:.2f})" for t in iaf)
    ratios = ", ".join(f"{t}/{lo} {time[t] / time[lo]:.2f} (thesis {implied[t] / implied[lo]:.2f})" for t in iaf[1:])
    return (
        f"Completion time. {vaf}. Among the constant filters the time ratios are {ratios}. The damping grows "
        f"{d[hi] / d[lo]:.1f}x from {lo} to {hi} while the synthetic operator's average force along the path "
        f"(absolute work / path length) goes from {res.force_N[lo]:.1f} N to {res.force_N[hi]:.1f} N ({g:.2f}x): at cruise "
        f"speed v ≈ f/d the operator {'slows down rather than pushing harder' if g < 1.5 else 'pushes harder against the higher damping'}, "
        f"as the model's effort-limited pace prescribes (EXPERIMENTS.md §1.2)."
    )


def _trials_by_volunteer(rows: Sequence[TrialRow], technique: str, field: str) -> dict[int, list[float]]:
    """{volunteer: `field` of each of its released trials with `technique`}."""
    groups: dict[int, list[float]] = {}
    for r in rows:
        if r.technique == technique and r.end == "released":
            groups.setdefault(r.volunteer, []).append(getattr(r, field))
    return groups


def _variance_share(groups: Sequence[Sequence[float]]) -> float:
    """Share of the variance of the pooled values explained by the group; nan without repetitions or variance."""
    values = np.array([v for g in groups for v in g])
    if len(groups) < 2 or len(values) <= len(groups) or values.var() == 0:
        return math.nan
    between = sum(len(g) * (np.mean(g) - values.mean()) ** 2 for g in groups) / len(values)
    return float(between / values.var())


def between_volunteer_share(rows: Sequence[TrialRow], technique: str, field: str) -> tuple[float, tuple[float, float]]:
    """Share of the variance of `field` (released trials) explained by the volunteer, with its 95 % interval over
    resampled volunteers (each with all its trials); nan without repetitions."""
    groups = list(_trials_by_volunteer(rows, technique, field).values())
    if len(groups) < 2:
        return math.nan, (math.nan, math.nan)
    boot = _variance_shares(groups, paired_stats.resample_indices(len(groups)))
    return _variance_share(groups), paired_stats.percentile_interval(boot)


def _variance_shares(groups: Sequence[Sequence[float]], idx: np.ndarray) -> np.ndarray:
    """`_variance_share` of the groups each row of idx picks ((resamples, picks) indices), all rows at once: the same
    two-pass sums over the pooled values (a resample's groups padded with nan and left out), so equal to it to
    rounding; nan where it is nan."""
    padded = _padded(groups)[idx]  # (resamples, picks, longest)
    n = np.sum(np.isfinite(padded), axis=2)  # each picked group's size
    n_all = n.sum(axis=1)
    mean = np.nansum(padded, axis=(1, 2)) / n_all
    var = np.nansum((padded - mean[:, None, None]) ** 2, axis=(1, 2)) / n_all
    group_mean = np.nanmean(padded, axis=2)
    between = np.sum(n * (group_mean - mean[:, None]) ** 2, axis=1) / n_all
    with np.errstate(divide="ignore", invalid="ignore"):
        share = between / var
    return np.where((n_all > idx.shape[1]) & (var != 0.0) & (idx.shape[1] >= 2), share, np.nan)


def _iqr(values: np.ndarray) -> float:
    return float(np.percentile(values, 75) - np.percentile(values, 25))


def _iqr_rows(values: np.ndarray) -> np.ndarray:
    """The interquartile range of each row, its nan entries left out (numpy's linear percentiles); a row needs one
    finite entry."""
    ordered = np.sort(values, axis=1)  # nan last
    last = np.sum(np.isfinite(values), axis=1) - 1

    def quantile(q: float) -> np.ndarray:
        pos = q * last
        below = np.floor(pos).astype(int)
        above = np.minimum(below + 1, last)
        a, b = (np.take_along_axis(ordered, i[:, None], axis=1)[:, 0] for i in (below, above))
        return a + (pos - below) * (b - a)

    return quantile(0.75) - quantile(0.25)


def _padded(groups: Sequence[Sequence[float]]) -> np.ndarray:
    """(groups, longest) array of the groups' values, nan after each group's end."""
    out = np.full((len(groups), max(len(g) for g in groups)), np.nan)
    for i, g in enumerate(groups):
        out[i, : len(g)] = g
    return out


@dataclass(frozen=True)
class TimeSpread(Claim):
    """The VAF's completion times spread less (interquartile range over the trials) than IAF-L's."""

    id = "time spread"
    statement = "VAF's spread smaller than IAF-L's"
    techniques = ("VAF", "IAF-L")

    def judge(self, results: Results) -> Judged | None:
        trials = {t: _trials_by_volunteer(results.rows, t, TIME) for t in self.techniques}
        common = sorted(set(trials["VAF"]) & set(trials["IAF-L"]))
        if len(common) < 2:
            return None
        vaf, iaf_l = (_padded([trials[t][v] for v in common]) for t in self.techniques)
        idx = paired_stats.resample_indices(len(common))  # the same volunteers for both, each with all its trials
        num, den = (_iqr_rows(a[idx].reshape(len(idx), -1)) for a in (vaf, iaf_l))
        with np.errstate(divide="ignore", invalid="ignore"):
            ci = paired_stats.percentile_interval(num / den)
        iqr = {"VAF": _iqr(vaf[np.isfinite(vaf)]), "IAF-L": _iqr(iaf_l[np.isfinite(iaf_l)])}
        point = iqr["VAF"] / iqr["IAF-L"] if iqr["IAF-L"] > 0 else math.nan
        return Judged({**iqr, "VAF/IAF-L": point}, {"VAF/IAF-L": Interval(*ci, len(common), BELOW_1)})

    def measured_text(self, verdict: Verdict) -> str:
        m, iv = verdict.measured, verdict.interval["VAF/IAF-L"]
        return f"IQR {m['VAF']:.2f} s vs {m['IAF-L']:.2f} s, ratio {_ci(m['VAF/IAF-L'], iv)}"

    def explain(self, verdict: Verdict) -> str:
        share = {t: between_volunteer_share(verdict.results.rows, t, TIME) for t in self.techniques}
        split = (
            "The differences between volunteers explain "
            + " and ".join(f"{v * 100:.0f} % [{lo * 100:.0f}, {hi * 100:.0f} %] ({t})" for t, (v, (lo, hi)) in share.items())
            + " of the variance of the time (intervals: volunteers resampled): "
            + ("the spread comes mostly from the sampled operators (preferred force and speed), which the filter does not "
               "remove." if all(v > 0.5 for v, _ in share.values()) else
               "the rest is the variation between a volunteer's own repetitions.")
            if all(math.isfinite(v) for v, _ in share.values())
            else "With one repetition per volunteer the spread cannot be split into between- and within-volunteer parts."
        )
        m, iv = verdict.measured, verdict.interval["VAF/IAF-L"]
        return (
            f"Time spread. IQR VAF {m['VAF']:.2f} s vs IAF-L {m['IAF-L']:.2f} s, ratio {_ci(m['VAF/IAF-L'], iv)} (thesis: "
            f"{self.statement}). {split}"
        )


# --- energy (fig. 4.7) and perceived effort (fig. 4.12) -------------------------------------------


def _order_pairs(order: Sequence[str]) -> dict[tuple[str, str], tuple[float, float]]:
    """Each neighbour pair of `order` (lowest first) as a ratio with the range that supports it, the VAF in the
    numerator as in summary.md's paired statistics: a < VAF is VAF / a above 1, any other a < b is a / b below 1."""
    return {(b, a) if b == "VAF" else (a, b): ABOVE_1 if b == "VAF" else BELOW_1 for a, b in zip(order, order[1:])}


def _vaf_ratio(res: Results, field: str, other: str) -> float:
    """VAF / other of the medians of the volunteer means of `field`."""
    return res.volunteer_median("VAF", field) / res.volunteer_median(other, field)


class _EffortClaim(Claim):
    """A claim on one effort measure (EFFORT_MEASURES), against the VAF and the campaign's constant filters."""

    field: str
    measure: str  # its name in summary.md

    def compares(self, results: Results) -> tuple[str, ...]:
        return ("VAF", *results.iaf())

    def judgeable(self, results: Results) -> bool:
        return bool(results.iaf()) and super().judgeable(results)


@dataclass(frozen=True)
class EnergyOrder(_EffortClaim):
    """The techniques ordered by one effort measure as the thesis orders its measured energy (fig. 4.7), judged on
    the ratios of neighbours in that order."""

    field: str
    measure: str
    unit: str
    statement = " < ".join(_ENERGY.least_first) + " (fig. 4.7, measured; an order, no number)"

    @property
    def id(self) -> str:
        return f"energy ({self.measure})"

    def judge(self, results: Results) -> Judged | None:
        order = [t for t in _ENERGY.least_first if t in self.compares(results)]
        judged = _ratios_judged(results, self.field, _order_pairs(order))
        if judged is None:
            return None
        medians = {t: results.volunteer_median(t, self.field) for t in order}
        return Judged({**medians, **judged.measured}, judged.interval)

    def measured_text(self, verdict: Verdict) -> str:
        medians = {t: verdict.measured[t] for t in self.compares(verdict.results)}
        order = " < ".join(f"{t} {medians[t]:.3g}" for t in sorted(medians, key=medians.__getitem__))
        return f"medians {order} {self.unit}; " + ", ".join(_ratio_text(verdict, name) for name in verdict.interval)

    def explain(self, verdict: Verdict) -> str:
        res = verdict.results
        iaf = res.constant_iaf()
        if not iaf:
            return ""
        lo, hi = iaf[0], iaf[-1]
        parts = ", ".join(f"{t} {res.force_N[t]:.1f} N x {res.volunteer_median(t, PATH):.2f} m" for t in ("VAF", *iaf))
        growth = {m: res.volunteer_median(hi, f) / res.volunteer_median(lo, f) for f, m, _ in EFFORT_MEASURES}
        others = ", ".join(f"the {m} changes by {g:.2f}x" for m, g in growth.items() if m != "absolute work")
        return (
            f"Energy. The absolute work is about the average force along the path times the path length: {parts}. "
            f"The thesis found energy rising steeply with damping; here the absolute work changes by "
            f"{growth['absolute work']:.2f}x from {lo} to {hi}, because the operator model keeps its force near a "
            f"preferred level and trades speed instead. The thesis does not say how its energy was computed, so part of "
            f"the difference may be the measure itself: from {lo} to {hi} {others} (force held over a longer time)."
        )


@dataclass(frozen=True)
class PerceivedEffortProxy(_EffortClaim):
    """One effort measure's VAF ratios against the questionnaire's perceived effort (fig. 4.12): a proxy comparison
    only, since effort perception is not modelled and the synthetic operator gives no marks."""

    field: str
    measure: str
    statement = (
        f"perceived effort (fig. 4.12; not modelled, compared as a proxy): VAF/IAF-L < "
        f"{_PERCEIVED.vaf_over_iaf_l_below_ratio:.2f}, VAF/IAF-M ≈ {_PERCEIVED.vaf_over_iaf_m_ratio:.2f}, VAF/IAF-H ≈ "
        f"{_PERCEIVED.vaf_over_iaf_h_ratio:.2f}"
    )

    @property
    def id(self) -> str:
        return f"perceived effort, proxy {self.measure}"

    def judge(self, results: Results) -> Judged | None:
        expected = {
            ("VAF", "IAF-L"): (-math.inf, _PERCEIVED.vaf_over_iaf_l_below_ratio),
            ("VAF", "IAF-M"): _band(_PERCEIVED.vaf_over_iaf_m_ratio, RATIO_TOL),
            ("VAF", "IAF-H"): _band(_PERCEIVED.vaf_over_iaf_h_ratio, RATIO_TOL),
        }
        return _ratios_judged(results, self.field, {p: r for p, r in expected.items() if p[1] in self.compares(results)})

    def measured_text(self, verdict: Verdict) -> str:
        return f"{self.measure}: " + ", ".join(_ratio_text(verdict, name) for name in verdict.interval)

    def explain(self, verdict: Verdict) -> str:
        res = verdict.results
        others = [t for t in ("IAF-M", "IAF-H") if t in res.iaf()]
        if not others:
            return ""
        ratios = "; ".join(
            f"{m} " + " and ".join(f"{_vaf_ratio(res, f, t):.2f}" for t in others) for f, m, _ in EFFORT_MEASURES
        )
        return (
            f"Perceived effort (proxy). The thesis's VAF/IAF-L under {_PERCEIVED.vaf_over_iaf_l_below_ratio:.2f}, VAF/IAF-M "
            f"{_PERCEIVED.vaf_over_iaf_m_ratio:.2f} and VAF/IAF-H {_PERCEIVED.vaf_over_iaf_h_ratio:.2f} are the volunteers' "
            f"marks of perceived effort (questionnaire, fig. 4.12), not the measured energy of fig. 4.7, which it states "
            f"only as an order. Effort perception is not modelled and the synthetic operator gives no marks, so the "
            f"'perceived effort, proxy' rows only ask whether a measured effort measure happens to scale like those marks: "
            f"VAF/{' and VAF/'.join(others)} are {ratios}. The work stays about force x path while the force-time measures "
            f"grow with the time, so which measure comes near the marks says how the model's effort scales, not what "
            f"people would feel."
        )


# --- positioning error (fig. 4.8) ----------------------------------------------------------------


class _ErrorClaim(Claim):
    """The final positioning error [mm] per technique; the three error claims share their explanation."""

    def _means_mm(self, results: Results) -> dict[str, float]:
        """The mean over volunteers of each volunteer's mean error [mm], by technique."""
        return {t: float(np.mean(list(m.values()))) * 1000 for t, m in results.volunteer_means(ERROR).items() if m}

    def explain(self, verdict: Verdict) -> str:
        return (
            f"Positioning error (means: {_listing(self._means_mm(verdict.results), '.1f', 'mm')}; thesis: under "
            f"{_ERROR_BOUND_MM:g} mm on average, VAF more precise than IAF-L, about equal to IAF-M). The final error is "
            f"where the synthetic operator decides it is at rest within its perceived tolerance and lets go: its tolerance "
            f"and goal-perception error are per-volunteer parameters (vol.* columns of trials.csv), so they, more than the "
            f"filter, set this number."
        )


@dataclass(frozen=True)
class ErrorLevel(_ErrorClaim):
    id = "error level"
    statement = f"mean < {_ERROR_BOUND_MM:g} mm for every technique"
    thesis = _ERROR_BOUND_MM

    def compares(self, results: Results) -> tuple[str, ...]:
        return ("VAF", *results.by)

    def judge(self, results: Results) -> Judged | None:
        mm = {t: np.array(list(m.values())) * 1000 for t, m in results.volunteer_means(ERROR).items()}
        if any(len(v) < 2 for v in mm.values()):
            return None
        return Judged(
            {t: float(v.mean()) for t, v in mm.items()},
            {t: Interval(*paired_stats.interval(v), len(v), (-math.inf, _ERROR_BOUND_MM)) for t, v in mm.items()},
        )

    def measured_text(self, verdict: Verdict) -> str:
        return ", ".join(f"{t} {_ci(verdict.measured[t], iv, '.1f')} mm" for t, iv in verdict.interval.items())


@dataclass(frozen=True)
class ErrorBelowIafL(_ErrorClaim):
    id = "error VAF vs IAF-L"
    statement = "VAF more precise than IAF-L"
    techniques = ("VAF", "IAF-L")

    def judge(self, results: Results) -> Judged | None:
        return _ratios_judged(results, ERROR, {("VAF", "IAF-L"): BELOW_1})

    def measured_text(self, verdict: Verdict) -> str:
        return _ratio_text(verdict, "VAF/IAF-L")


@dataclass(frozen=True)
class ErrorAsIafM(_ErrorClaim):
    id = "error VAF vs IAF-M"
    statement = "about equal"
    techniques = ("VAF", "IAF-M")

    def judge(self, results: Results) -> Judged | None:
        return _ratios_judged(results, ERROR, {("VAF", "IAF-M"): (1.0 / ABOUT_EQUAL_FACTOR, ABOUT_EQUAL_FACTOR)})

    def measured_text(self, verdict: Verdict) -> str:
        return _ratio_text(verdict, "VAF/IAF-M")


# --- path length (fig. 4.9) ----------------------------------------------------------------------


def _lengths_text(lengths: Mapping[str, float]) -> str:
    return _listing(lengths, ".3f", "m")


def _path_judged(results: Results, expected: Mapping[tuple[str, str], tuple[float, float]]) -> Judged | None:
    """The path-length ratios `expected`, with the median path over volunteers of each technique they name."""
    judged = _ratios_judged(results, PATH, expected)
    if judged is None:
        return None
    techniques = dict.fromkeys(t for pair in expected for t in pair)
    return Judged({**{t: results.volunteer_median(t, PATH) for t in techniques}, **judged.measured}, judged.interval)


@dataclass(frozen=True)
class PathVafShortest(Claim):
    id = "path VAF"
    statement = "VAF shortest"

    def compares(self, results: Results) -> tuple[str, ...]:
        return ("VAF", *results.by)

    def judgeable(self, results: Results) -> bool:
        return len(results.by) >= 2 and super().judgeable(results)

    def judge(self, results: Results) -> Judged | None:
        return _path_judged(results, {("VAF", t): BELOW_1 for t in results.by if t != "VAF"})

    def measured_text(self, verdict: Verdict) -> str:
        return f"VAF {verdict.measured['VAF']:.3f} m; " + ", ".join(_ratio_text(verdict, n, ".3f") for n in verdict.interval)

    def explain(self, verdict: Verdict) -> str:
        length = verdict.measured
        if "IAF-L" not in length:
            return ""
        return (
            f"Path length. VAF's median path is {length['VAF'] / length['IAF-L'] * 100:.0f} % of IAF-L's (thesis: "
            f"{self.statement}). In the model the VAF can shorten the path only through the operator's haptic layer "
            f"(steering toward the direction that feels easier, EXPERIMENTS.md §1.4); the planned route around the column "
            f"is the same for every technique."
        )


@dataclass(frozen=True)
class PathIafByInertia(Claim):
    id = "path IAF"
    statement = "the higher the inertia the longer"

    def compares(self, results: Results) -> tuple[str, ...]:
        return ("VAF", *results.iaf())  # like every claim here, judged beside the VAF

    def judgeable(self, results: Results) -> bool:
        return len(results.iaf()) >= 2 and super().judgeable(results)

    def judge(self, results: Results) -> Judged | None:
        iaf = results.iaf()
        return _path_judged(results, {(a, b): BELOW_1 for a, b in zip(iaf, iaf[1:])})

    def measured_text(self, verdict: Verdict) -> str:
        return ", ".join(_ratio_text(verdict, name, ".3f") for name in verdict.interval)

    def explain(self, verdict: Verdict) -> str:
        res = verdict.results
        iaf = res.constant_iaf()
        tau_s = {t: m / d for t, (m, d) in res.constant_filters.items() if t in iaf}
        return (
            "Path length with constant filters: the thesis explains its longer paths at higher inertia by the harder "
            "turning of a heavier filter. But every constant filter here has the same time constant m/d ("
            + _listing(tau_s, ".2f", "s")
            + ", equal bandwidth), so a heavier filter changes direction in the same time, and at its lower speed over a "
            "shorter distance; an operator who pushes along a planned route then gets about the same path ("
            + _lengths_text({t: verdict.measured[t] for t in iaf})
            + "). The thesis's effect must come from how people pushed, which the model does not contain."
        )


# --- damping against normalised time (figs. 4.10-4.11) ------------------------------------------


class _DampingClaim(Claim):
    """A feature of the VAF's mean damping profile (the DampingShape field `feature`), judged on its interval over
    resampled volunteers; the three damping claims share their explanation."""

    feature: str

    @property
    def holds_in(self) -> tuple[float, float]:
        """The range of the feature where the claim holds."""
        raise NotImplementedError

    def judgeable(self, results: Results) -> bool:
        return results.shape is not None and results.shape_intervals is not None

    def judge(self, results: Results) -> Judged | None:
        shape, ci = results.shape, results.shape_intervals  # not None: judgeable
        return Judged(shape._asdict(), {self.feature: Interval(*ci.bounds[self.feature], ci.n_volunteers, self.holds_in)})

    def explain(self, verdict: Verdict) -> str:
        s, bounds = verdict.measured, verdict.results.shape_intervals.bounds
        return (
            f"Damping profile. The mean VAF damping settles at d_min {_share_text(s, bounds, 't_settle')} (thesis ≈ "
            f"{_DAMPING.at_min_from_t_over_T * 100:.0f} %) and stays there for {_share_text(s, bounds, 'settled_share')} "
            f"(thesis ≈ {_DAMPING.at_min_for_t_over_T * 100:.0f} %; {s['share_at_min'] * 100:.0f} % in all stretches), and "
            f"peaks at {s['end_peak_fraction'] * 100:.0f} % of the way to d_max while braking (thesis: nearly d_max). The "
            f"damping is at d_min only while the operator's horizontal force lies along the easy axis v1 (c = 1); the mean "
            f"over trials rises wherever some operators push across it, e.g. while going around the column, in the "
            f"exploratory variations of the push direction, or while correcting near the goal."
        )


def _share_text(shape: Mapping[str, float], bounds: Mapping[str, tuple[float, float]], feature: str) -> str:
    """A share of t/T with its interval, 'at 41 % [35, 55 %] of t/T'; a profile that never reaches d_min says so."""
    value, (lo, hi) = shape[feature], bounds[feature]
    at = "at " if feature == "t_settle" else ""
    point = "never" if math.isnan(value) else f"{at}{value * 100:.0f} %"
    return f"{point} [{lo * 100:.0f}, {hi * 100:.0f} %] of t/T"


class _DampingTime(_DampingClaim):
    """A time of the mean damping at d_min (a share of t/T) near the thesis's."""

    thesis: float

    @property
    def holds_in(self) -> tuple[float, float]:
        return _band(self.thesis, DAMPING_TIME_TOL)

    def measured_text(self, verdict: Verdict) -> str:
        return _share_text(verdict.measured, verdict.results.shape_intervals.bounds, self.feature)


@dataclass(frozen=True)
class DampingSettles(_DampingTime):
    id = "damping settles at d_min"
    statement = f"after ≈ {_DAMPING.at_min_from_t_over_T * 100:.0f} % of t/T"
    thesis = _DAMPING.at_min_from_t_over_T
    feature = "t_settle"


@dataclass(frozen=True)
class DampingStays(_DampingTime):
    id = "damping stays at d_min"
    statement = f"for ≈ {_DAMPING.at_min_for_t_over_T * 100:.0f} % of t/T"
    thesis = _DAMPING.at_min_for_t_over_T
    feature = "settled_share"

    def measured_text(self, verdict: Verdict) -> str:
        return f"for {super().measured_text(verdict)} ({verdict.measured['share_at_min'] * 100:.0f} % in all)"


@dataclass(frozen=True)
class DampingBraking(_DampingClaim):
    id = "damping while braking"
    statement = "mean nearly reaches d_max at the goal"
    feature = "end_peak_fraction"
    holds_in = (BRAKING_PEAK_MIN, math.inf)

    def measured_text(self, verdict: Verdict) -> str:
        iv = verdict.interval[self.feature]
        return (
            f"peak {verdict.measured[self.feature] * 100:.0f} % [{iv.lo * 100:.0f}, {iv.hi * 100:.0f} %] of the way "
            f"d_min -> d_max"
        )


CLAIMS: tuple[Claim, ...] = (
    *TIME_RATIOS,
    TimeSpread(),
    *(claim for field, measure, unit in EFFORT_MEASURES
      for claim in (EnergyOrder(field, measure, unit), PerceivedEffortProxy(field, measure))),
    ErrorLevel(),
    ErrorBelowIafL(),
    ErrorAsIafM(),
    PathVafShortest(),
    PathIafByInertia(),
    DampingSettles(),
    DampingStays(),
    DampingBraking(),
)
