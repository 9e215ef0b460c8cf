"""The thesis's claims on the known-goal campaign (EXPERIMENTS.md sec. 2), one object each: its check and its explanation.

`claim.check(results)` judges the claim on one campaign's statistics and returns a `Verdict`: it holds, it does
not hold, or it cannot be judged (a technique it compares is not in the campaign or has no released trial; no
damping profile). The verdict carries the measured numbers it compares, the thesis's value (its statement
where the thesis gives no number) and the results it was judged on. `claim.explain(verdict)` is the text
summary.md gives for a claim that does not hold, generated from those numbers: one paragraph a line, "" when
there is nothing to add. Claims with one cause share one paragraph (the three time ratios, the three
positioning-error claims, the two energy measures, the three damping features); summary.md shows it once.

A claim is a point comparison of medians (means for the positioning error) with the tolerances below; no
interval or test statistic is computed. The thesis's numbers come from experiments/thesis.py.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from experiments.thesis import THESIS

if TYPE_CHECKING:
    from experiments.known_goal.summary import DampingShape, TechniqueSummary
    from experiments.known_goal.tables import TrialRow

IAFS = ("IAF-L", "IAF-M", "IAF-H")  # the constant filters, by increasing inertia
TIME, ERROR, PATH, ABS_WORK = "completion_time_s", "position_error_m", "path_length_m", "energy_abs_J"
TIME_RATIO_TOL = 0.10  # a time ratio agrees within ± this of the thesis's
DAMPING_TIME_TOL = 0.10  # a damping time agrees within ± this share of t/T
ABOUT_EQUAL_FACTOR = 1.25  # 'about equal': a ratio within this factor either way
BRAKING_PEAK_MIN = 0.8  # 'nearly reaches d_max': at least this fraction of the way d_min -> d_max
TOLERANCES = (
    f"Tolerances for 'agrees': time ratios within ±{TIME_RATIO_TOL:.2f}, damping times within ±{DAMPING_TIME_TOL * 100:g} % "
    f"of t/T, error 'about equal' within a factor {ABOUT_EQUAL_FACTOR:g}, braking peak ≥ {BRAKING_PEAK_MIN * 100:g} % of "
    "the way to d_max; orderings must match exactly. Energy is compared on both work measures because the thesis does "
    "not define its measure."
)
_DAMPING = THESIS.damping
_ERROR_BOUND_MM = THESIS.position_error.mean_below_m * 1000.0


class Status(enum.Enum):
    HOLDS = "holds"
    FAILS = "does not hold"
    UNJUDGED = "cannot be judged"


class Results(NamedTuple):
    """What the claims are judged on: one campaign's statistics."""

    by: Mapping[str, TechniqueSummary]  # technique -> its statistics over the released trials
    shape: DampingShape | None  # features of the VAF's mean damping profile; None without one
    rows: Sequence[TrialRow]  # every trial (the spread's split between volunteers, the explanations)
    constant_filters: Mapping[str, tuple[float, float]]  # constant-parameter technique -> (m [kg], d [N·s/m])
    force_N: Mapping[str, float]  # technique -> average force along the path (absolute work / path length)

    def released(self, techniques: Sequence[str]) -> bool:
        """Every one of `techniques` is in the campaign with at least one released trial."""
        return all(t in self.by and self.by[t].n_released > 0 for t in techniques)

    def median(self, technique: str, field: str) -> float:
        return self.by[technique].stat(field).median

    def iaf(self) -> list[str]:
        """The constant filters of the campaign, by increasing inertia."""
        return [t for t in IAFS if t in self.by]

    def constant_iaf(self) -> list[str]:
        """The constant filters of the campaign whose (m, d) is known, by increasing inertia."""
        return [t for t in self.iaf() if t in self.constant_filters]


class Verdict(NamedTuple):
    claim: str  # the claim's id
    status: Status
    measured: Mapping[str, float]  # by name: a technique's value, a ratio ('VAF/IAF-M'), a DampingShape field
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
        if not self.judgeable(results):
            return Verdict(self.id, Status.UNJUDGED, {}, self.thesis, results)
        holds, measured = self.judge(results)
        return Verdict(self.id, Status.HOLDS if holds else Status.FAILS, measured, self.thesis, results)

    techniques: tuple[str, ...] = ("VAF",)  # the techniques it compares, unless they depend on the campaign

    def compares(self, results: Results) -> tuple[str, ...]:
        """The techniques it compares."""
        return self.techniques

    def judgeable(self, results: Results) -> bool:
        """Every technique it compares is in the campaign with a released trial."""
        return results.released(self.compares(results))

    def judge(self, results: Results) -> tuple[bool, Mapping[str, float]]:
        """Whether it holds, and the measured numbers compared (only called when judgeable)."""
        raise NotImplementedError

    def measured_text(self, verdict: Verdict) -> str:
        """The measured side of summary.md's table."""
        raise NotImplementedError

    def explain(self, verdict: Verdict) -> str:
        raise NotImplementedError


def _pct(ratio: float) -> str:
    """A ratio as a signed percentage change: 1.05 -> '+5 %'."""
    return f"{(ratio - 1.0) * 100:+.0f} %"


def _listing(values: Mapping[str, float], fmt: str, unit: str) -> str:
    return ", ".join(f"{t} {v:{fmt}} {unit}" for t, v in values.items())


# --- completion time (fig. 4.6) ------------------------------------------------------------------


@dataclass(frozen=True)
class TimeRatio(Claim):
    """The VAF's median completion time over a constant filter's, against the thesis's ratio."""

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

    def judge(self, results: Results) -> tuple[bool, Mapping[str, float]]:
        r = results.median("VAF", TIME) / results.median(self.other, TIME)
        return abs(r - self.thesis_ratio) <= TIME_RATIO_TOL, {f"VAF/{self.other}": r}

    def measured_text(self, verdict: Verdict) -> str:
        r = verdict.measured[f"VAF/{self.other}"]
        return f"{r:.2f} ({_pct(r)})"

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
    time = {t: res.median(t, TIME) for t in res.by}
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


def between_volunteer_share(rows: Sequence[TrialRow], technique: str, field: str) -> float:
    """Share of the variance of `field` (released trials) explained by the volunteer; nan without repetitions."""
    groups: dict[int, list[float]] = {}
    for r in rows:
        if r.technique == technique and r.end == "released":
            groups.setdefault(r.volunteer, []).append(getattr(r, field))
    values = np.array([v for g in groups.values() for v in g])
    if len(groups) < 2 or len(values) <= len(groups) or values.var() == 0:
        return math.nan
    between = sum(len(g) * (np.mean(g) - values.mean()) ** 2 for g in groups.values()) / len(values)
    return float(between / values.var())


@dataclass(frozen=True)
class TimeSpread(Claim):
    """The VAF's completion times spread less (interquartile range) than IAF-L's."""

    id = "time spread"
    statement = "VAF's spread smaller than IAF-L's"
    techniques = ("VAF", "IAF-L")

    def judge(self, results: Results) -> tuple[bool, Mapping[str, float]]:
        iqr = {t: results.by[t].stat(TIME).iqr for t in self.techniques}
        return iqr["VAF"] < iqr["IAF-L"], iqr

    def measured_text(self, verdict: Verdict) -> str:
        return f"IQR {verdict.measured['VAF']:.2f} s vs {verdict.measured['IAF-L']:.2f} s"

    def explain(self, verdict: Verdict) -> str:
        share = {t: between_volunteer_share(verdict.results.rows, t, TIME) for t in verdict.measured}
        split = (
            f"The differences between volunteers explain {share['VAF'] * 100:.0f} % (VAF) and {share['IAF-L'] * 100:.0f} % "
            f"(IAF-L) of the variance of the time: the spread comes mostly from the sampled operators (preferred force "
            f"and speed), which the filter does not remove."
            if all(math.isfinite(v) for v in share.values())
            else "With one repetition per volunteer the spread cannot be split into between- and within-volunteer parts."
        )
        iqr = verdict.measured
        return f"Time spread. IQR VAF {iqr['VAF']:.2f} s vs IAF-L {iqr['IAF-L']:.2f} s (thesis: {self.statement}). {split}"


# --- energy (fig. 4.7) ---------------------------------------------------------------------------


@dataclass(frozen=True)
class EnergyOrder(Claim):
    """The techniques ordered by median work: IAF-L lowest, VAF next, then IAF-M and IAF-H."""

    field: str
    measure: str  # its name in summary.md
    statement = "IAF-L lowest, VAF slightly above, much below IAF-M and IAF-H"

    @property
    def id(self) -> str:
        return f"energy ({self.measure})"

    def compares(self, results: Results) -> tuple[str, ...]:
        return ("VAF", *results.iaf())

    def judgeable(self, results: Results) -> bool:
        return bool(results.iaf()) and super().judgeable(results)

    def judge(self, results: Results) -> tuple[bool, Mapping[str, float]]:
        work = {t: results.median(t, self.field) for t in self.compares(results)}
        expected = [t for t in ("IAF-L", "VAF", "IAF-M", "IAF-H") if t in work]
        return sorted(work, key=work.__getitem__) == expected, work

    def measured_text(self, verdict: Verdict) -> str:
        work = verdict.measured
        return "order " + " < ".join(f"{t} {work[t]:.1f} J" for t in sorted(work, key=work.__getitem__))

    def explain(self, verdict: Verdict) -> str:
        res = verdict.results
        iaf = res.constant_iaf()
        if not iaf:
            return ""
        parts = ", ".join(f"{t} {res.force_N[t]:.1f} N x {res.median(t, PATH):.2f} m" for t in ("VAF", *iaf))
        return (
            f"Energy. The absolute work is about the average force along the path times the path length: {parts}. "
            f"The thesis found energy rising steeply with damping; here it changes by "
            f"{res.median(iaf[-1], ABS_WORK) / res.median(iaf[0], ABS_WORK):.2f}x from {iaf[0]} to {iaf[-1]}, "
            f"because the operator model keeps its force near a preferred level and trades speed instead. "
            f"The thesis does not say how its energy was computed, so part of the difference may be the measure itself."
        )


# --- positioning error (fig. 4.8) ----------------------------------------------------------------


class _ErrorClaim(Claim):
    """The mean final positioning error [mm] per technique; the three error claims share their explanation."""

    def _means_mm(self, results: Results) -> dict[str, float]:
        return {t: results.by[t].stat(ERROR).mean * 1000 for t in results.by}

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

    def judge(self, results: Results) -> tuple[bool, Mapping[str, float]]:
        means = self._means_mm(results)
        return all(v < _ERROR_BOUND_MM for v in means.values()), means

    def measured_text(self, verdict: Verdict) -> str:
        return _listing(verdict.measured, ".1f", "mm")


@dataclass(frozen=True)
class ErrorBelowIafL(_ErrorClaim):
    id = "error VAF vs IAF-L"
    statement = "VAF more precise than IAF-L"
    techniques = ("VAF", "IAF-L")

    def judge(self, results: Results) -> tuple[bool, Mapping[str, float]]:
        means = {t: v for t, v in self._means_mm(results).items() if t in self.techniques}
        return means["VAF"] < means["IAF-L"], means

    def measured_text(self, verdict: Verdict) -> str:
        return f"{verdict.measured['VAF']:.1f} vs {verdict.measured['IAF-L']:.1f} mm (mean)"


@dataclass(frozen=True)
class ErrorAsIafM(_ErrorClaim):
    id = "error VAF vs IAF-M"
    statement = "about equal"
    techniques = ("VAF", "IAF-M")

    def judge(self, results: Results) -> tuple[bool, Mapping[str, float]]:
        means = self._means_mm(results)
        r = means["VAF"] / means["IAF-M"]
        return 1.0 / ABOUT_EQUAL_FACTOR <= r <= ABOUT_EQUAL_FACTOR, {"VAF/IAF-M": r}

    def measured_text(self, verdict: Verdict) -> str:
        return f"VAF/IAF-M = {verdict.measured['VAF/IAF-M']:.2f}"


# --- path length (fig. 4.9) ----------------------------------------------------------------------


def _lengths_text(lengths: Mapping[str, float]) -> str:
    return _listing(lengths, ".3f", "m")


@dataclass(frozen=True)
class PathVafShortest(Claim):
    id = "path VAF"
    statement = "VAF shortest"

    def compares(self, results: Results) -> tuple[str, ...]:
        return ("VAF", *results.by)

    def judge(self, results: Results) -> tuple[bool, Mapping[str, float]]:
        lengths = {t: results.median(t, PATH) for t in results.by}
        return min(lengths, key=lengths.__getitem__) == "VAF", lengths

    def measured_text(self, verdict: Verdict) -> str:
        return _lengths_text(verdict.measured)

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

    def judge(self, results: Results) -> tuple[bool, Mapping[str, float]]:
        iaf = results.iaf()
        lengths = {t: results.median(t, PATH) for t in iaf}
        return all(lengths[a] < lengths[b] for a, b in zip(iaf, iaf[1:])), lengths

    def measured_text(self, verdict: Verdict) -> str:
        return _lengths_text(verdict.measured)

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
    """A feature of the VAF's mean damping profile; the three damping claims share their explanation."""

    def judgeable(self, results: Results) -> bool:
        return results.shape is not None

    def judge(self, results: Results) -> tuple[bool, Mapping[str, float]]:
        shape = results.shape  # not None: judgeable
        return self._holds(shape), shape._asdict()

    def _holds(self, shape: DampingShape) -> bool:
        raise NotImplementedError

    def explain(self, verdict: Verdict) -> str:
        s = verdict.measured
        return (
            f"Damping profile. The mean VAF damping settles at d_min at {s['t_settle'] * 100:.0f} % of t/T (thesis ≈ "
            f"{_DAMPING.at_min_from_t_over_T * 100:.0f} %) and stays there for {s['settled_share'] * 100:.0f} % of t/T (thesis ≈ "
            f"{_DAMPING.at_min_for_t_over_T * 100:.0f} %; {s['share_at_min'] * 100:.0f} % in all stretches), and peaks at "
            f"{s['end_peak_fraction'] * 100:.0f} % of the way to d_max while braking (thesis: nearly d_max). The damping is at "
            f"d_min only while the operator's horizontal force lies along the easy axis v1 (c = 1); the mean over trials rises "
            f"wherever some operators push across it, e.g. while going around the column, in the exploratory variations of "
            f"the push direction, or while correcting near the goal."
        )


class _DampingTime(_DampingClaim):
    """A time of the mean damping at d_min (the DampingShape field `feature`, a share of t/T) near the thesis's."""

    feature: str
    thesis: float

    def _holds(self, shape: DampingShape) -> bool:
        return abs(getattr(shape, self.feature) - self.thesis) <= DAMPING_TIME_TOL


@dataclass(frozen=True)
class DampingSettles(_DampingTime):
    id = "damping settles at d_min"
    statement = f"after ≈ {_DAMPING.at_min_from_t_over_T * 100:.0f} % of t/T"
    thesis = _DAMPING.at_min_from_t_over_T
    feature = "t_settle"

    def measured_text(self, verdict: Verdict) -> str:
        return f"at {verdict.measured['t_settle'] * 100:.0f} % of t/T"


@dataclass(frozen=True)
class DampingStays(_DampingTime):
    id = "damping stays at d_min"
    statement = f"for ≈ {_DAMPING.at_min_for_t_over_T * 100:.0f} % of t/T"
    thesis = _DAMPING.at_min_for_t_over_T
    feature = "settled_share"

    def measured_text(self, verdict: Verdict) -> str:
        s = verdict.measured
        return f"for {s['settled_share'] * 100:.0f} % of t/T ({s['share_at_min'] * 100:.0f} % in all)"


@dataclass(frozen=True)
class DampingBraking(_DampingClaim):
    id = "damping while braking"
    statement = "mean nearly reaches d_max at the goal"

    def _holds(self, shape: DampingShape) -> bool:
        return shape.end_peak_fraction >= BRAKING_PEAK_MIN

    def measured_text(self, verdict: Verdict) -> str:
        return f"peak {verdict.measured['end_peak_fraction'] * 100:.0f} % of the way d_min -> d_max"


CLAIMS: tuple[Claim, ...] = (
    *TIME_RATIOS,
    TimeSpread(),
    EnergyOrder("energy_abs_J", "absolute work"),
    EnergyOrder("energy_net_J", "net work"),
    ErrorLevel(),
    ErrorBelowIafL(),
    ErrorAsIafM(),
    PathVafShortest(),
    PathIafByInertia(),
    DampingSettles(),
    DampingStays(),
    DampingBraking(),
)
