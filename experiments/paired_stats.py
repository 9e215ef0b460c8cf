"""Paired statistics between techniques, with volunteers as the unit (scipy.stats).

Every volunteer tries every technique, so techniques are compared within volunteers: each volunteer's
repetitions of a technique are first averaged (released trials only), then
- Friedman's test across all the techniques (volunteers with a mean for each),
- Wilcoxon's signed-rank test of one technique against each other one, Holm-corrected over those
  comparisons of the metric (zero differences split between the signs, `zero_method="zsplit"`),
- the matched-pairs rank-biserial correlation r as effect size (Kerby 2014: the share of the signed-rank sum
  in favour of the positive differences minus the share against; -1..1),
- the ratio of the medians of the volunteer means, with a 95 % percentile bootstrap interval that resamples
  volunteers (pairs kept together; 10 000 resamples, fixed seed, so a summary is reproducible),
- for a statistic of whole volunteers (each with all its trials, e.g. a spread over trials or a mean profile),
  its bootstrap distribution over resampled volunteers (`resample_units`) and its interval (`percentile_interval`).
A claim about a ratio is supported only when the whole interval lies on its side (`side_of`); an interval
that spans the boundary is inconclusive.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from typing import Any, NamedTuple

import numpy as np

BOOTSTRAP_RESAMPLES = 10_000
CONFIDENCE = 0.95


class FriedmanResult(NamedTuple):
    metric: str
    n_volunteers: int  # volunteers with a mean for every technique
    statistic: float  # Friedman's chi-square
    p: float


class PairedComparison(NamedTuple):
    metric: str
    technique: str  # e.g. "VAF"
    other: str  # e.g. "IAF-L"
    n_volunteers: int  # volunteers with a mean for both
    median: float  # median over volunteers of `technique`'s volunteer means
    median_other: float
    ratio: float  # median / median_other
    ratio_ci: tuple[float, float]  # 95 % bootstrap interval of the ratio (volunteers resampled)
    p: float  # Wilcoxon signed-rank, two-sided
    p_holm: float  # Holm-corrected over the comparisons of this metric
    effect_r: float  # matched-pairs rank-biserial correlation of technique - other


def volunteer_means(rows: Sequence[Any], metric: str, techniques: Sequence[str]) -> dict[str, dict[int, float]]:
    """{technique: {volunteer: mean of `metric` over the volunteer's released trials}} (non-finite values skipped)."""
    sums: dict[tuple[str, int], list[float]] = {}
    for r in rows:
        value = float(getattr(r, metric))
        if r.technique in techniques and r.end == "released" and math.isfinite(value):
            sums.setdefault((r.technique, r.volunteer), []).append(value)
    return {t: {v: float(np.mean(x)) for (tt, v), x in sorted(sums.items()) if tt == t} for t in techniques}


def holm(p_values: Sequence[float]) -> list[float]:
    """Holm's step-down adjustment: p_(i) * (m - i + 1), made monotone and capped at 1 (order kept)."""
    m = len(p_values)
    order = sorted(range(m), key=lambda i: p_values[i])
    adjusted = [0.0] * m
    running = 0.0
    for rank, i in enumerate(order):
        running = max(running, min(1.0, (m - rank) * p_values[i]))
        adjusted[i] = running
    return adjusted


def rank_biserial(differences: Sequence[float]) -> float:
    """Matched-pairs rank-biserial correlation: (R+ - R-) / (R+ + R-) over the ranks of |d| (zeros dropped)."""
    from scipy import stats

    d = np.asarray([x for x in differences if x != 0.0], dtype=float)
    if d.size == 0:
        return 0.0
    ranks = stats.rankdata(np.abs(d))
    return float((ranks[d > 0].sum() - ranks[d < 0].sum()) / ranks.sum())


def friedman(means: Mapping[str, Mapping[int, float]], metric: str) -> FriedmanResult | None:
    """Friedman's test over the volunteers that have a mean for every technique (None for < 3 techniques or
    < 2 such volunteers)."""
    from scipy import stats

    techniques = list(means)
    common = sorted(set.intersection(*(set(m) for m in means.values()))) if means else []
    if len(techniques) < 3 or len(common) < 2:
        return None
    samples = [[means[t][v] for v in common] for t in techniques]
    if all(np.ptp(np.array(samples)[:, i]) == 0.0 for i in range(len(common))):
        return FriedmanResult(metric, len(common), 0.0, 1.0)  # every volunteer the same under every technique
    res = stats.friedmanchisquare(*samples)
    return FriedmanResult(metric, len(common), float(res.statistic), float(res.pvalue))


def compare(
    means: Mapping[str, Mapping[int, float]], metric: str, technique: str, others: Sequence[str], seed: int = 0
) -> list[PairedComparison]:
    """`technique` against each of `others` on the volunteers both have (comparisons with < 2 pairs are left out)."""
    from scipy import stats

    rows: list[PairedComparison] = []
    p_raw: list[float] = []
    for other in others:
        common = sorted(set(means.get(technique, {})) & set(means.get(other, {})))
        if len(common) < 2:
            continue
        a = np.array([means[technique][v] for v in common])
        b = np.array([means[other][v] for v in common])
        d = a - b
        p = 1.0 if not np.any(d) else float(stats.wilcoxon(a, b, zero_method="zsplit").pvalue)
        lo_hi = _ratio_interval(a, b, seed)
        med_a, med_b = float(np.median(a)), float(np.median(b))
        rows.append(PairedComparison(metric, technique, other, len(common), med_a, med_b, _ratio(med_a, med_b), lo_hi,
                                     p, p, rank_biserial(d)))  # fmt: skip
        p_raw.append(p)
    return [r._replace(p_holm=q) for r, q in zip(rows, holm(p_raw))]


class PairedDifference(NamedTuple):
    n: int  # pairs
    mean_difference: float  # mean of a - b
    mean_ci: tuple[float, float]  # 95 % bootstrap interval of the mean difference (pairs resampled)
    p: float  # Wilcoxon signed-rank, two-sided
    effect_r: float  # matched-pairs rank-biserial correlation of a - b


def paired_difference(a: Sequence[float], b: Sequence[float], seed: int = 0) -> PairedDifference:
    """a - b over pairs (e.g. one volunteer and goal under two conditions): mean, bootstrap interval, Wilcoxon."""
    from scipy import stats

    x, y = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if x.shape != y.shape or x.size < 2:
        raise ValueError(f"paired_difference needs two equal-length samples of >= 2 pairs, got {x.size} and {y.size}")
    d = x - y
    p = 1.0 if not np.any(d) else float(stats.wilcoxon(x, y, zero_method="zsplit").pvalue)
    return PairedDifference(d.size, float(d.mean()), interval(d, np.mean, seed), p, rank_biserial(d))


def interval(x: Sequence[float], statistic: Any = np.mean, seed: int = 0) -> tuple[float, float]:
    """95 % percentile bootstrap interval of statistic(x) (`BOOTSTRAP_RESAMPLES` resamples, fixed seed)."""
    values = np.asarray(x, dtype=float)
    if values.size == 0:
        return (math.nan, math.nan)
    boot = statistic(values[resample_indices(values.size, seed)], axis=1)
    alpha = (1.0 - CONFIDENCE) / 2.0
    lo, hi = np.quantile(boot, [alpha, 1.0 - alpha])
    return (float(lo), float(hi))


def median_text(x: Sequence[float], digits: int = 2) -> str:
    """'median [lo, hi]' of the finite values of x with its 95 % bootstrap interval (`interval`), '-' if none."""
    v = [a for a in x if math.isfinite(a)]
    if not v:
        return "-"
    lo, hi = interval(v, np.median)
    return f"{np.median(v):.{digits}f} [{lo:.{digits}f}, {hi:.{digits}f}]"


def resample_indices(n_units: int, seed: int = 0) -> np.ndarray:
    """`BOOTSTRAP_RESAMPLES` resamples of range(n_units) with replacement (fixed seed), one per row."""
    return np.random.default_rng(seed).integers(0, n_units, size=(BOOTSTRAP_RESAMPLES, n_units))


def resample_units(n_units: int, statistic: Callable[[np.ndarray], float | np.ndarray], seed: int = 0) -> np.ndarray:
    """statistic(idx) on each resample idx of `resample_indices`: the bootstrap distribution of a statistic that
    needs whole units together (a volunteer with all its trials), one row per resample (a vector-valued statistic
    gives one column per component)."""
    return np.array([statistic(i) for i in resample_indices(n_units, seed)], dtype=float)


def percentile_interval(samples: Sequence[float] | np.ndarray) -> tuple[float, float]:
    """95 % percentile interval of bootstrap samples, the non-finite ones (e.g. a ratio over zero) left out;
    (nan, nan) when none is finite."""
    values = np.asarray(samples, dtype=float)
    values = values[np.isfinite(values)]
    if values.size == 0:
        return (math.nan, math.nan)
    alpha = (1.0 - CONFIDENCE) / 2.0
    lo, hi = np.quantile(values, [alpha, 1.0 - alpha])
    return (float(lo), float(hi))


def side_of(ci: tuple[float, float], boundary: float) -> str:
    """'below' / 'above' when the whole interval lies on one side of `boundary`, else 'inconclusive'."""
    lo, hi = ci
    if hi < boundary:
        return "below"
    if lo > boundary:
        return "above"
    return "inconclusive"


def _ratio(a: float, b: float) -> float:
    return a / b if b != 0.0 else math.nan


def _ratio_interval(a: np.ndarray, b: np.ndarray, seed: int) -> tuple[float, float]:
    """Percentile bootstrap of median(a)/median(b), resampling the volunteers (pairs) with replacement."""
    idx = resample_indices(len(a), seed)
    num, den = np.median(a[idx], axis=1), np.median(b[idx], axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        return percentile_interval(num / den)
