"""Statistics of the paper's experiment tables (Sec. VII): rates, intervals, aggregation.

* :func:`wilson` - a binary outcome's count, rate and 95% Wilson score interval;
* :func:`paired_bootstrap` - the mean paired difference with a percentile
  bootstrap 95% interval (seeded ``numpy.random.Generator``);
* :func:`episode_first` - Table III's aggregation: a per-episode statistic,
  then the median over each task's episodes, then the median across tasks
  ("episode-first and task-balanced").
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

Z95 = 1.959963984540054  # the two-sided 95% normal quantile


@dataclass(frozen=True)
class Proportion:
    """successes / trials with the Wilson 95% interval."""

    successes: int
    trials: int
    rate: float
    low: float
    high: float

    def __str__(self) -> str:
        if not self.trials:
            return "0/0"
        return (
            f"{self.successes}/{self.trials} ({100 * self.rate:.1f}%, "
            f"95% CI {100 * self.low:.1f}-{100 * self.high:.1f})"
        )


def wilson(successes: int, trials: int, z: float = Z95) -> Proportion:
    """The Wilson score interval of a binomial proportion (NaN rate for 0 trials)."""
    if trials < 0 or not 0 <= successes <= trials:
        raise ValueError(f"wilson: need 0 <= successes <= trials, got {successes}/{trials}")
    if trials == 0:
        return Proportion(0, 0, math.nan, math.nan, math.nan)
    p = successes / trials
    den = 1 + z * z / trials
    centre = (p + z * z / (2 * trials)) / den
    half = z * math.sqrt(p * (1 - p) / trials + z * z / (4 * trials * trials)) / den
    return Proportion(successes, trials, p, max(0.0, centre - half), min(1.0, centre + half))


@dataclass(frozen=True)
class PairedDifference:
    """Mean of ``a - b`` over pairs, its bootstrap 95% interval and the pair count."""

    mean: float
    low: float
    high: float
    n: int


def paired_bootstrap(
    a: Sequence[float], b: Sequence[float], rng: np.random.Generator, resamples: int = 2000
) -> PairedDifference:
    """Mean paired difference a - b with a percentile bootstrap interval (NaN pairs dropped)."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    if a.shape != b.shape:
        raise ValueError(f"paired_bootstrap: {a.shape} and {b.shape} are not paired")
    d = (a - b)[np.isfinite(a - b)]
    if d.size == 0:
        return PairedDifference(math.nan, math.nan, math.nan, 0)
    idx = rng.integers(0, d.size, (resamples, d.size))
    means = d[idx].mean(axis=1)
    lo, hi = np.percentile(means, [2.5, 97.5])
    return PairedDifference(float(d.mean()), float(lo), float(hi), int(d.size))


def episode_first(per_task: Mapping[str, Sequence[float]]) -> float:
    """Median over each task's episode values (NaNs dropped), then median across tasks."""
    medians = []
    for values in per_task.values():
        v = np.asarray(values, float)
        v = v[np.isfinite(v)]
        if v.size:
            medians.append(float(np.median(v)))
    return float(np.median(medians)) if medians else math.nan


def reduction(baseline: float, ours: float) -> float:
    """Relative reduction (baseline - ours) / baseline in percent (NaN if undefined)."""
    if not (math.isfinite(baseline) and math.isfinite(ours)) or baseline == 0:
        return math.nan
    return 100.0 * (baseline - ours) / baseline
