"""Mechanism metrics of asynchronous chunk realization (paper, eq. 4 and Table III).

Per valid handoff: the post-hoc phase ``s*_h`` (the state measured at
``t_h`` projected onto the incoming path), ``delta_s = s~_h - s*_h``, the
phase error ``e_s = |delta_s|`` in seconds and the skipped (``delta_s > 0``)
or repeated (``delta_s < 0``) base arc length ``L_p(s*_h, s~_h)``.  Per
episode: P50/P95 of the phase error over its handoffs, the summed skipped
and repeated arc, the candidate-trajectory rejection rate, unsafe
publications (a committed trajectory that failed the dense check),
collisions, and the realization time per chunk.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

import numpy as np


@dataclass(frozen=True)
class HandoffRecord:
    """One valid handoff (module doc); times in simulated seconds, arcs in metres."""

    t_obs: float
    t_arrive: float
    t_handoff: float
    s_nom: float
    s_tilde: float
    s_star: float
    projected: bool  # MPAR's projection was accepted (False for nominal-time and RTC)

    @property
    def delta(self) -> float:
        return self.s_tilde - self.s_star

    @property
    def error(self) -> float:
        return abs(self.delta)


@dataclass(frozen=True)
class ChunkRecord:
    """One arriving chunk: accepted or rejected, why, and the realization time (wall ms)."""

    t_obs: float
    t_arrive: float
    accepted: bool
    reason: str
    realize_ms: float
    unsafe: bool = False
    iterations: int = 0
    # what the chunk asked for (diagnostics only, never success): the gripper command per
    # entry and the base distance from the observed position to its last position target
    grip: tuple[float, ...] = ()
    reach: float = math.nan


WALL_CLOCK = ("realize_ms", "realize_p50_ms", "realize_p95_ms")  # measured, not simulated


def without_wall_clock(record):
    """``record`` (nested dicts and lists, e.g. an episode's JSON) without the
    :data:`WALL_CLOCK` fields, which differ between two runs of the same episode."""
    if isinstance(record, dict):
        return {k: without_wall_clock(v) for k, v in record.items() if k not in WALL_CLOCK}
    if isinstance(record, list):
        return [without_wall_clock(v) for v in record]
    return record


def arc_split(path, s_star: float, s_tilde: float) -> tuple[float, float]:
    """(skipped, repeated) base arc of one handoff (eq. 4)."""
    arc = path.arc_between(s_star, s_tilde)
    return (arc, 0.0) if s_tilde > s_star else (0.0, arc)


def _pct(values, q: float) -> float:
    return float(np.percentile(values, q)) if len(values) else math.nan


@dataclass
class EpisodeMetrics:
    """The per-episode aggregates of the module doc (NaN where nothing was measured)."""

    handoffs: int = 0
    chunks: int = 0
    rejected: int = 0
    phase_p50: float = math.nan
    phase_p95: float = math.nan
    skipped_arc: float = 0.0
    repeated_arc: float = 0.0
    unsafe_publications: int = 0
    collisions: int = 0
    realize_p50_ms: float = math.nan
    realize_p95_ms: float = math.nan
    projected: int = 0
    rejection_reasons: dict = field(default_factory=dict)

    @property
    def rejection_rate(self) -> float:
        return self.rejected / self.chunks if self.chunks else math.nan

    def to_dict(self) -> dict:
        out = asdict(self)
        out["rejection_rate"] = self.rejection_rate
        return out


def episode_metrics(handoffs, chunks, arcs) -> EpisodeMetrics:
    """Aggregate the records of one episode; ``arcs`` are (skipped, repeated) per handoff."""
    errors = [h.error for h in handoffs]
    times = [c.realize_ms for c in chunks]
    reasons: dict[str, int] = {}
    for c in chunks:
        if not c.accepted:
            key = c.reason.split(":")[0]
            reasons[key] = reasons.get(key, 0) + 1
    return EpisodeMetrics(
        handoffs=len(handoffs),
        chunks=len(chunks),
        rejected=sum(not c.accepted for c in chunks),
        phase_p50=_pct(errors, 50),
        phase_p95=_pct(errors, 95),
        skipped_arc=float(sum(a[0] for a in arcs)),
        repeated_arc=float(sum(a[1] for a in arcs)),
        unsafe_publications=sum(c.unsafe for c in chunks),
        realize_p50_ms=_pct(times, 50),
        realize_p95_ms=_pct(times, 95),
        projected=sum(h.projected for h in handoffs),
        rejection_reasons=reasons,
    )
