"""A simulated clock with scheduled events.

All timing in an episode (controller ticks, chunk arrivals, injected latency)
is expressed in simulated seconds, so an experiment that delays a chunk by
500 ms is deterministic and independent of how fast this machine is.
"""

from __future__ import annotations

import heapq
import itertools
from collections.abc import Callable


class SimClock:
    """Counts physics steps of length ``dt`` and fires callbacks at given times.

    Time is ``steps * dt`` (an integer step count, so no drift accumulates).
    An event scheduled at time ``t`` fires on the first tick whose new time is
    ``>= t - dt/2``; events at equal times fire in the order they were added.
    """

    def __init__(self, dt: float) -> None:
        if not dt > 0:
            raise ValueError(f"SimClock: dt must be positive, got {dt}")
        self.dt = float(dt)
        self.steps = 0
        self._events: list[tuple[float, int, Callable[[float], None]]] = []
        self._order = itertools.count()

    @property
    def t(self) -> float:
        return self.steps * self.dt

    def schedule(self, at: float, callback: Callable[[float], None]) -> None:
        """Call ``callback(now)`` when the clock reaches simulated time ``at``."""
        if at != at:  # NaN
            raise ValueError("SimClock.schedule: time is NaN")
        heapq.heappush(self._events, (float(at), next(self._order), callback))

    def schedule_in(self, delay: float, callback: Callable[[float], None]) -> None:
        if delay < 0:
            raise ValueError(f"SimClock.schedule_in: negative delay {delay}")
        self.schedule(self.t + delay, callback)

    @property
    def pending(self) -> int:
        return len(self._events)

    def tick(self) -> None:
        """Advance one step and fire every event that is now due."""
        self.steps += 1
        now = self.t
        while self._events and self._events[0][0] <= now + 0.5 * self.dt:
            _, _, callback = heapq.heappop(self._events)
            callback(now)

    def reset(self) -> None:
        self.steps = 0
        self._events.clear()
