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
from dataclasses import dataclass

import numpy as np

CONDITIONS = ("C0", "C1", "C2", "C3")
EXTRA_LATENCY = {"C0": 0.0, "C1": 0.25, "C2": 0.5, "C3": 0.5}


@dataclass(frozen=True)
class LatencySettings:
    """Native latency model and the C3 hold."""

    native: str = "distribution"  # "distribution" or "measured"
    native_median: float = 0.08  # s
    native_log_sd: float = 0.2
    native_min: float = 0.03  # s
    hold: float = 0.25  # s, the C3 command stall
    hold_window: tuple[float, float] = (1.0, 4.0)  # s, when the stall may start

    def __post_init__(self) -> None:
        if self.native not in ("distribution", "measured"):
            raise ValueError(
                f"latency.native must be 'distribution' or 'measured', got {self.native!r}"
            )
        for name in ("native_median", "native_log_sd", "native_min", "hold"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v >= 0):
                raise ValueError(f"latency.{name} must be finite and >= 0, got {v!r}")
        lo, hi = self.hold_window
        if not 0 <= lo <= hi:
            raise ValueError(f"latency.hold_window must be 0 <= lo <= hi, got {self.hold_window}")


class LatencyModel:
    """The latency of each chunk and the hold window of one episode under one condition."""

    def __init__(
        self, condition: str, settings: LatencySettings, rng: np.random.Generator, t0: float = 0.0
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
