"""The ``runtime`` group's schema: realization (projection, bridges, limits), latency and
the oracle, composed by :class:`RuntimeConfig` into :class:`~pipeline.config.schema.Config`
(one frozen dataclass per sub-group, checked in ``__post_init__`` as the rest of the schema).

These are the runtime's own records too: :mod:`pipeline.runtime.realization.mpar`,
``realize``, :mod:`pipeline.runtime.episode.latency` and ``sources`` take them as they are,
and a bundle's ``runtime.json`` is read back through the same
:func:`~pipeline.config.validate.build` (``pipeline.runtime.settings.runtime_settings``).
A field ``configs/runtime/mpar.yaml`` sets has no default here (the YAML states it); a
field it does not set is a library default, stated once here.  They live in
``pipeline.config``, not in the runtime, since :mod:`pipeline.infra` imports this package
and must reach no domain package through it (``tests/infra/test_boundaries.py``).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Literal

from pipeline import constants as C
from pipeline.config.checks import positive
from pipeline.config.errors import ConfigError


@dataclass(frozen=True)
class ProjectionConfig:
    """MPAR's projection window W(s_nom) and acceptance rule (eq. 3)."""

    back: float  # s of phase before s_nom
    ahead: float  # s of phase after s_nom
    min_improvement: float  # D(s_hat) must be below (1 - this) D(s_nom)
    max_disagreement: float  # recovery bound on D(s_hat): beyond, the path is not ours
    step: float = 0.005  # s, projection grid

    def __post_init__(self) -> None:
        positive("runtime.projection", self, "step")


@dataclass(frozen=True)
class BridgeConfig:
    """Candidate C2 bridge durations (s) and join progress rates (Sec. V-B)."""

    durations: tuple[float, ...]
    rates: tuple[float, ...]  # progress rates ds/dt at the join, tried in order
    min_suffix: float  # s of path that must remain after the join
    check_dt: float = 0.02  # s, the candidates' limit check

    def __post_init__(self) -> None:
        if not self.durations or not self.rates or min(self.durations + self.rates) <= 0:
            raise ConfigError("runtime.bridge: durations and rates must be non-empty and > 0")
        positive("runtime.bridge", self, "check_dt")


@dataclass(frozen=True)
class RealizeConfig:
    """Size and weights of the progress-parameterised MINCO realization (eq. 5-6)."""

    intervals: int  # M, tracking intervals after the join
    max_iter: int  # L-BFGS iterations
    cross_track: float  # J_cont, per m^2 s
    along_track: float
    energy: float = 1e-3  # J_smooth per trajectory
    time: float = 1.0  # J_smooth time term, per second
    yaw: float = 40.0  # per rad^2 s
    joint: float = 40.0
    rate: float = 4.0  # J_prog: (ds/dt - 1)^2 per interval
    rate_variation: float = 4.0
    stagnation: float = 100.0
    min_rate: float = 0.3
    reach: float = 10.0
    limits: float = 1e3  # J_feas limit penalties
    collision: float = 1e4
    activation: float = 0.15  # m: the collision term is priced when the path comes this close
    final_rest: float = 0.6  # s, initial duration of the final interval to rest
    n_intervals: int = 8  # samples per piece of the sampled terms
    rel_tol: float = 1e-4

    def __post_init__(self) -> None:
        positive("runtime.realize", self, "intervals", "max_iter", "n_intervals")
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if f.type == "float" and not (math.isfinite(v) and v >= 0):
                raise ConfigError(f"runtime.realize.{f.name} must be finite and >= 0, got {v!r}")
        if self.cross_track < self.along_track:
            raise ConfigError("runtime.realize.cross_track must be >= along_track (Sec. V-C)")


@dataclass(frozen=True)
class LimitsConfig:
    """Platform limits of J_feas and the dense check; the optimiser uses them tightened."""

    v_max: float
    a_max: float
    tilt_max: float
    body_rate_max: float
    yaw_rate_max: float
    joint_rate_fraction: float
    opt_tighten: float
    clearance: float
    whole_body: bool  # also the links, gripper and a held object against the skill's groups
    whole_body_check: float  # the dense check keeps this fraction of the expert's margins

    def __post_init__(self) -> None:
        if not 0 <= self.whole_body_check <= 1:
            raise ConfigError(
                f"runtime.limits.whole_body_check must be in [0, 1], got {self.whole_body_check}"
            )
        positive("runtime.limits", self, "v_max", "a_max", "tilt_max")
        positive("runtime.limits", self, "body_rate_max", "yaw_rate_max", "joint_rate_fraction")
        if not 0 <= self.opt_tighten < 0.5:
            raise ConfigError(
                f"runtime.limits.opt_tighten must be in [0, 0.5), got {self.opt_tighten}"
            )


@dataclass(frozen=True)
class LatencyConfig:
    """C0's native latency model and C3's command hold (Sec. VII-C)."""

    native: Literal["distribution", "measured"]  # or the source's own inference time
    native_median: float  # s
    native_log_sd: float
    native_min: float  # s
    hold: float  # s, the C3 command stall
    hold_window: tuple[float, float]  # s, when the stall may start

    def __post_init__(self) -> None:
        if self.native not in ("distribution", "measured"):
            raise ConfigError(
                f"runtime.latency.native must be 'distribution' or 'measured', got {self.native!r}"
            )
        for name in ("native_median", "native_log_sd", "native_min", "hold"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v >= 0):
                raise ConfigError(f"runtime.latency.{name} must be finite and >= 0, got {v!r}")
        if len(self.hold_window) != 2 or not 0 <= self.hold_window[0] <= self.hold_window[1]:
            raise ConfigError(
                f"runtime.latency.hold_window must be [lo, hi], 0 <= lo <= hi, "
                f"got {list(self.hold_window)}"
            )


@dataclass(frozen=True)
class OracleConfig:
    """Noise (standard deviations) of the oracle chunk source, in the trained form."""

    noise_pos: float  # m, on dp^B
    noise_yaw: float  # rad
    noise_joint: float  # rad

    def __post_init__(self) -> None:
        for name in ("noise_pos", "noise_yaw", "noise_joint"):
            if not getattr(self, name) >= 0:
                raise ConfigError(f"runtime.oracle.{name} must be >= 0, got {getattr(self, name)}")

    @property
    def exact(self) -> bool:
        """No noise at all (the source needs no random generator)."""
        return not (self.noise_pos or self.noise_yaw or self.noise_joint)


@dataclass(frozen=True)
class RecoveryConfig:
    """Re-observe, re-ground and retry after a detected local failure (beyond the paper).

    The mission executor runs it in the evaluation's ``full+recovery`` variant (and in
    ``uam-run-mission --recovery``); ``full`` is the paper's executor, which goes on after a
    failed skill.  ``max_attempts`` counts the first try.
    """

    max_attempts: int  # tries of one local skill, the first included
    online_update: bool  # re-observe with the cameras and update the Scene Graph first
    move_threshold: float = 0.04  # m: an estimate farther than this from its node moves it
    image_width: int = 160  # the depth + segmentation views of the re-observation
    image_height: int = 120

    def __post_init__(self) -> None:
        positive("runtime.recovery", self, "max_attempts", "move_threshold")
        positive("runtime.recovery", self, "image_width", "image_height")


@dataclass(frozen=True)
class RuntimeConfig:
    """Closed-loop realization of asynchronous action chunks (paper, Sec. V).

    ``realization`` is the method a bundle deploys (MPAR by default); the evaluate
    stage compares all three.  ``t_target`` / ``t_lead`` schedule the handoff.
    """

    realization: Literal["mpar", "nominal_time", "rtc_direct"]
    chunk_len: int
    chunk_dt: float
    t_target: float
    t_lead: float
    rtc_exec_horizon: int
    obs_period: float
    projection: ProjectionConfig
    bridge: BridgeConfig
    realize: RealizeConfig
    limits: LimitsConfig
    latency: LatencyConfig
    oracle: OracleConfig
    recovery: RecoveryConfig
    check_dt: float = 0.01  # s, the dense feasibility check before commitment
    cull_distance: float = 0.5  # m: obstacles farther than this at 0.1 s samples go unchecked
    check_before_commit: bool = True  # False: commit even when the dense check fails

    def __post_init__(self) -> None:
        if self.chunk_len != C.CHUNK_LEN or self.chunk_dt != C.CHUNK_DT:
            raise ConfigError(
                f"runtime.chunk_len/chunk_dt must be the data contract's {C.CHUNK_LEN} and "
                f"{C.CHUNK_DT}, got {self.chunk_len} and {self.chunk_dt}"
            )
        positive("runtime", self, "t_target", "t_lead", "obs_period", "check_dt", "cull_distance")
        if not 1 <= self.rtc_exec_horizon <= C.CHUNK_LEN:
            raise ConfigError(f"runtime.rtc_exec_horizon must be in [1, {C.CHUNK_LEN}]")
