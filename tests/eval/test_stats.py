"""Wilson intervals, the paired bootstrap and Table III's episode-first aggregation."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pipeline.eval.stats import episode_first, paired_bootstrap, reduction, wilson


def test_wilson_matches_the_closed_form_and_its_edges():
    p = wilson(39, 60)  # the paper's MPAR local-skill count
    assert p.rate == pytest.approx(0.65)
    assert p.low == pytest.approx(0.5235, abs=1e-3) and p.high == pytest.approx(0.7583, abs=1e-3)
    zero, full = wilson(0, 10), wilson(10, 10)
    assert zero.low == 0.0 and 0.25 < zero.high < 0.35
    assert full.high == pytest.approx(1.0) and full.low > 0.65
    assert math.isnan(wilson(0, 0).rate) and str(wilson(0, 0)) == "0/0"
    with pytest.raises(ValueError, match="successes"):
        wilson(5, 3)


def test_paired_bootstrap_is_seeded_and_covers_the_true_difference():
    rng = np.random.default_rng(0)
    a = rng.normal(1.0, 0.2, 60)
    b = a - 0.2 + rng.normal(0, 0.05, 60)
    r1 = paired_bootstrap(a, b, np.random.default_rng(5))
    r2 = paired_bootstrap(a, b, np.random.default_rng(5))
    assert r1 == r2 and r1.n == 60 and r1.low < 0.2 < r1.high and r1.low > 0.15
    with_nan = paired_bootstrap(np.append(a, np.nan), np.append(b, 1.0), np.random.default_rng(5))
    assert with_nan.n == 60
    with pytest.raises(ValueError, match="paired"):
        paired_bootstrap([1.0], [1.0, 2.0], np.random.default_rng(0))


def test_episode_first_is_the_median_of_task_medians():
    per_task = {"grasp": [0.1, 0.2, 0.9], "water": [0.5, np.nan], "store": [0.3, 0.4]}
    assert episode_first(per_task) == pytest.approx(0.35)  # medians 0.2, 0.5, 0.35
    assert math.isnan(episode_first({"a": [np.nan]}))
    assert reduction(0.51, 0.31) == pytest.approx(39.2, abs=0.1) and math.isnan(reduction(0, 1))
