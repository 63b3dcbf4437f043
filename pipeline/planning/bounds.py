"""Named, validated limits for the planners and the feasibility check.

GCOPTER passes its limits as positional vectors (``magnitudeBounds``); here
each limit has a name, a unit and a check, so a swapped or NaN bound is a
ValueError at construction instead of a silently wrong plan.  Thrust is
mass-normalised (m/s^2, ``|acc + g e_z|``), as in
:mod:`pipeline.robot.flatness`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from pipeline.constants import GRAVITY
from pipeline.robot.params import JointLimits, UAMParams


def _positive(owner: str, record, *names: str) -> None:
    """ValueError naming ``<owner>.<name>`` for a field ``name`` of ``record`` that is set and not
    a positive finite number."""
    for name in names:
        v = getattr(record, name)
        if v is None:
            continue
        if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
            raise ValueError(f"{owner}.{name} must be a positive finite number, got {v!r}")


# the base's limits a motion profile sets; the thrust range comes from the rotors
PROFILE_LIMITS = ("v_max", "a_max", "tilt_max", "body_rate_max", "yaw_rate_max")


@dataclass(frozen=True)
class BaseBounds:
    """Limits of the aerial base along a flat-output trajectory.

    ``body_rate_max`` bounds the roll/pitch rate ``sqrt(p^2 + q^2)``
    (the rate of the thrust direction); ``None`` disables a limit.
    """

    v_max: float = 2.0  # m/s, speed
    a_max: float = 4.0  # m/s^2, acceleration magnitude
    thrust_min: float | None = 3.0  # m/s^2, |acc + g e_z| >= this
    thrust_max: float | None = 18.0  # m/s^2
    tilt_max: float | None = 0.6  # rad, angle of the body z axis from vertical
    body_rate_max: float | None = None  # rad/s, roll/pitch rate
    yaw_rate_max: float | None = 1.5  # rad/s

    def __post_init__(self) -> None:
        _positive("BaseBounds", self, "v_max", "a_max", "thrust_min", "thrust_max")
        _positive("BaseBounds", self, "tilt_max", "body_rate_max", "yaw_rate_max")
        lo, hi = self.thrust_min, self.thrust_max
        if lo is not None and hi is not None and not lo < GRAVITY < hi:
            raise ValueError(
                f"BaseBounds: thrust range [{lo}, {hi}] m/s^2 must contain hover (g = {GRAVITY})"
            )
        if self.tilt_max is not None and not self.tilt_max < math.pi / 2:
            raise ValueError(f"BaseBounds.tilt_max must be below pi/2, got {self.tilt_max}")

    def tightened(self, fraction: float) -> BaseBounds:
        """Every limit moved inwards by ``fraction`` (the planner's safety factor).

        Penalties are soft, so the optimiser targets slightly tighter limits
        and the dense feasibility check tests the real ones.
        """
        if not (math.isfinite(fraction) and 0 <= fraction < 0.5):
            raise ValueError(f"fraction must be in [0, 0.5), got {fraction}")
        down = lambda v: None if v is None else v * (1.0 - fraction)  # noqa: E731
        up = lambda v: None if v is None else v * (1.0 + fraction)  # noqa: E731
        return BaseBounds(
            v_max=down(self.v_max),
            a_max=down(self.a_max),
            thrust_min=up(self.thrust_min),
            thrust_max=down(self.thrust_max),
            tilt_max=down(self.tilt_max),
            body_rate_max=down(self.body_rate_max),
            yaw_rate_max=down(self.yaw_rate_max),
        )

    @classmethod
    def from_params(cls, params: UAMParams, thrust_fraction: float = 0.8, **kw) -> BaseBounds:
        """Bounds whose ``thrust_max`` is ``thrust_fraction`` of the UAM's maximum thrust."""
        if not 0 < thrust_fraction <= 1:
            raise ValueError(f"thrust_fraction must be in (0, 1], got {thrust_fraction}")
        return cls(thrust_max=thrust_fraction * params.max_thrust / params.total_mass, **kw)

    @classmethod
    def from_profile(cls, params: UAMParams, profile) -> BaseBounds:
        """:meth:`from_params` with the :data:`PROFILE_LIMITS` read off ``profile``: any record
        that names them (the expert's ``MotionProfile``, the ``runtime.limits`` config)."""
        return cls.from_params(params, **{k: getattr(profile, k) for k in PROFILE_LIMITS})


def _triple(owner: str, name: str, v) -> tuple[float, float, float]:
    try:
        t = tuple(float(x) for x in v)
    except TypeError as exc:
        raise ValueError(f"{owner}.{name} must be a sequence of 3 numbers, got {v!r}") from exc
    if len(t) != 3 or not all(math.isfinite(x) for x in t):
        raise ValueError(f"{owner}.{name} must hold 3 finite numbers, got {v!r}")
    return t


@dataclass(frozen=True)
class ArmBounds:
    """Position (rad) and rate (rad/s) limits of the three arm joints."""

    lower: tuple[float, float, float]
    upper: tuple[float, float, float]
    rate: tuple[float, float, float]

    def __post_init__(self) -> None:
        for name in ("lower", "upper", "rate"):
            object.__setattr__(self, name, _triple("ArmBounds", name, getattr(self, name)))
        for j, (lo, hi, r) in enumerate(zip(self.lower, self.upper, self.rate, strict=True)):
            if not lo < hi:
                raise ValueError(f"ArmBounds: joint {j + 1} lower {lo} >= upper {hi}")
            if not r > 0:
                raise ValueError(f"ArmBounds: joint {j + 1} rate {r} must be positive")

    @classmethod
    def from_limits(cls, limits: JointLimits, margin: float = 0.0, rate_fraction: float = 1.0):
        """Joint limits shrunk by ``margin`` rad and rates scaled by ``rate_fraction``."""
        if not (math.isfinite(margin) and margin >= 0):
            raise ValueError(f"margin must be finite and >= 0, got {margin}")
        if not 0 < rate_fraction <= 1:
            raise ValueError(f"rate_fraction must be in (0, 1], got {rate_fraction}")
        return cls(
            lower=tuple(v + margin for v in limits.lower),
            upper=tuple(v - margin for v in limits.upper),
            rate=tuple(v * rate_fraction for v in limits.rate),
        )


@dataclass(frozen=True)
class ClearanceBounds:
    """Required clearance (m) between every collision sphere and the scene."""

    margin: float = 0.05

    def __post_init__(self) -> None:
        if not (isinstance(self.margin, int | float) and math.isfinite(self.margin)):
            raise ValueError(f"ClearanceBounds.margin must be finite, got {self.margin!r}")
        if self.margin < 0:
            raise ValueError(f"ClearanceBounds.margin must be >= 0, got {self.margin}")
