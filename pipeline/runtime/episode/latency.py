"""Asynchronous-execution conditions C0-C3 on the simulated clock (paper, Sec. VII-C).

* C0: native inference and communication only: the latency of each chunk is
  the measured inference time reported by the chunk source (``measured``) or
  a draw from a configured log-normal (``native_median``, ``native_log_sd``)
  with a floor, so that experiments are deterministic and independent of
  this machine's load;
* C1 / C2: C0 plus 250 / 500 ms added to each completed chunk;
* C3: C2 plus one 250 ms hold of the latest base and arm commands per
  episode, at a seeded time, while physics and state estimation go on.

All randomness comes from the ``numpy.random.Generator`` passed in.
"""

from __future__ import annotations

import math

import numpy as np

from pipeline.config.runtime_schema import LatencyConfig

CONDITIONS = ("C0", "C1", "C2", "C3")
EXTRA_LATENCY = {"C0": 0.0, "C1": 0.25, "C2": 0.5, "C3": 0.5}


class LatencyModel:
    """The latency of each chunk and the hold window of one episode under one condition."""

    def __init__(
        self, condition: str, settings: LatencyConfig, rng: np.random.Generator, t0: float = 0.0
    ) -> None:
        """``t0``: the episode's start on the simulated clock (the hold window is after it)."""
        if condition not in CONDITIONS:
            raise ValueError(
                f"unknown latency condition {condition!r}; expected one of {CONDITIONS}"
            )
        self.condition, self.settings, self.rng = condition, settings, rng
        self.extra = EXTRA_LATENCY[condition]
        lo, hi = settings.hold_window
        start = float(t0) + float(rng.uniform(lo, hi))
        self.hold = (start, start + settings.hold) if condition == "C3" else None

    def native(self, measured_s: float | None = None) -> float:
        """The native inference + communication latency of one chunk (s)."""
        st = self.settings
        if st.native == "measured" and measured_s is not None:
            return max(float(measured_s), st.native_min)
        draw = st.native_median * math.exp(st.native_log_sd * float(self.rng.standard_normal()))
        return max(draw, st.native_min)

    def latency(self, measured_s: float | None = None) -> float:
        """Total observation-to-arrival latency of one chunk (s)."""
        return self.native(measured_s) + self.extra

    def held(self, t: float) -> bool:
        """Whether the command stream is stalled at simulated time t."""
        return self.hold is not None and self.hold[0] <= t < self.hold[1]
