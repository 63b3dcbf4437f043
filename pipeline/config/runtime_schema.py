"""The ``runtime`` group's schema: realization (projection, bridges, limits), latency and
the oracle, composed by :class:`RuntimeConfig` into :class:`~pipeline.config.schema.Config`
(one frozen dataclass per sub-group, checked in ``__post_init__`` as the rest of the schema)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from pipeline import constants as C
from pipeline.config.checks import positive
from pipeline.config.errors import ConfigError


@dataclass(frozen=True)
class ProjectionConfig:
    """MPAR's projection window W(s_nom) and acceptance rule (eq. 3)."""

    back: float
    ahead: float
    min_improvement: float
    max_disagreement: float


@dataclass(frozen=True)
class BridgeConfig:
    """Candidate C2 bridge durations (s) and join progress rates (Sec. V-B)."""

    durations: tuple[float, ...]
    rates: tuple[float, ...]
    min_suffix: float

    def __post_init__(self) -> None:
        if not self.durations or not self.rates or min(self.durations + self.rates) <= 0:
            raise ConfigError("runtime.bridge: durations and rates must be non-empty and > 0")


@dataclass(frozen=True)
class RealizeConfig:
    """Size and main weights of the progress-parameterised MINCO realization (eq. 5-6)."""

    intervals: int
    max_iter: int
    cross_track: float
    along_track: float

    def __post_init__(self) -> None:
        positive("runtime.realize", intervals=self.intervals, max_iter=self.max_iter)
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
        positive(
            "runtime.limits",
            v_max=self.v_max,
            a_max=self.a_max,
            tilt_max=self.tilt_max,
            body_rate_max=self.body_rate_max,
            yaw_rate_max=self.yaw_rate_max,
            joint_rate_fraction=self.joint_rate_fraction,
        )
        if not 0 <= self.opt_tighten < 0.5:
            raise ConfigError(
                f"runtime.limits.opt_tighten must be in [0, 0.5), got {self.opt_tighten}"
            )


@dataclass(frozen=True)
class LatencyConfig:
    """C0's native latency model and C3's command hold (Sec. VII-C)."""

    native: Literal["distribution", "measured"]
    native_median: float
    native_log_sd: float
    native_min: float
    hold: float
    hold_window: tuple[float, float]


@dataclass(frozen=True)
class OracleConfig:
    """Noise (standard deviations) of the oracle chunk source, in the trained form."""

    noise_pos: float
    noise_yaw: float
    noise_joint: float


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

    def __post_init__(self) -> None:
        if self.chunk_len != C.CHUNK_LEN or self.chunk_dt != C.CHUNK_DT:
            raise ConfigError(
                f"runtime.chunk_len/chunk_dt must be the data contract's {C.CHUNK_LEN} and "
                f"{C.CHUNK_DT}, got {self.chunk_len} and {self.chunk_dt}"
            )
        positive("runtime", t_target=self.t_target, t_lead=self.t_lead, obs_period=self.obs_period)
        if not 1 <= self.rtc_exec_horizon <= C.CHUNK_LEN:
            raise ConfigError(f"runtime.rtc_exec_horizon must be in [1, {C.CHUNK_LEN}]")
