"""Latency conditions C0-C3 on the simulated clock."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from pipeline.config.errors import ConfigError
from pipeline.runtime.episode.latency import CONDITIONS, LatencyModel
from tests.runtime.support import runtime_config


def _latency(**kw):
    return dataclasses.replace(runtime_config().latency, **kw)


def _model(cond, seed=0, **kw):
    return LatencyModel(cond, _latency(**kw), np.random.default_rng(seed))


def test_conditions_add_250_and_500_ms_to_the_native_latency():
    native = [
        _model(c).latency() - {"C0": 0, "C1": 0.25, "C2": 0.5, "C3": 0.5}[c] for c in CONDITIONS
    ]
    assert all(n == pytest.approx(native[0]) for n in native)  # the same draws under each
    assert 0.03 <= native[0] < 0.3


def test_only_c3_holds_once_for_250_ms():
    for cond in ("C0", "C1", "C2"):
        m = _model(cond)
        assert m.hold is None and not any(m.held(t) for t in np.arange(0, 6, 0.01))
    m = _model("C3", seed=3)
    lo, hi = m.hold
    assert hi - lo == pytest.approx(0.25) and 1.0 <= lo <= 4.0
    held = [t for t in np.arange(0, 6, 0.002) if m.held(t)]
    assert held[0] >= lo and held[-1] < hi and len(held) == pytest.approx(125, abs=1)


def test_same_seed_same_latencies_and_measured_mode():
    a, b = _model("C2", 7), _model("C2", 7)
    assert [a.latency() for _ in range(5)] == [b.latency() for _ in range(5)]
    m = _model("C1", native="measured")
    assert m.latency(0.1) == pytest.approx(0.35) and m.latency(0.001) == pytest.approx(0.28)
    assert m.latency(None) > 0.25  # nothing measured: the distribution


def test_bad_settings_are_refused():
    with pytest.raises(ValueError, match="unknown latency condition 'C4'"):
        _model("C4")
    with pytest.raises(ConfigError, match=r"runtime\.latency\.native"):
        _latency(native="wall")
    with pytest.raises(ConfigError, match=r"runtime\.latency\.hold_window"):
        _latency(hold_window=(3.0, 1.0))


def test_an_episode_starting_later_holds_after_its_own_start():
    first = _model("C3", seed=3)
    later = LatencyModel("C3", _latency(), np.random.default_rng(3), t0=20.0)
    assert later.hold == pytest.approx((first.hold[0] + 20.0, first.hold[1] + 20.0))
    assert not later.held(first.hold[0]) and later.held(first.hold[0] + 20.0)
