"""Failure detection from the robot's onboard signals: the records and the monitor.

Part of closed-loop failure recovery: a :class:`FailureMonitor` is fed one
:class:`~pipeline.sim.onboard.OnboardSignals` per physics step of a local skill and returns
the :class:`Detection` records that step raised.  Each detector (:mod:`.detectors`) watches
for one kind and fires at most once, so the first detection of each kind is kept with its
time.  The detectors see the onboard signals and what the executor knows of the skill
before it runs, :class:`SkillExpectation` (the width across the pads of the object it
grasps or holds and its TCP goal, both from the layout or Scene Graph; whether it starts
holding; its time budget), and nothing else: no object pose, no contact with a named
object, no predicate.

Detections are recorded only.  Success stays decided by the simulator's predicates
(:mod:`pipeline.tasks.predicates`); a monitor changes nothing about the episode it watches.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import asdict, dataclass, fields

import numpy as np

from pipeline import constants as C
from pipeline.robot.params import DEFAULT_PARAMS, UAMParams
from pipeline.scene.layout import SceneLayout
from pipeline.tasks import geometry as G
from pipeline.tasks.goals import interaction_goal

MISSED_GRASP = "missed_grasp"
DROPPED_PAYLOAD = "dropped_payload"
STALLED = "stalled"
LOCAL_TIMEOUT = "local_timeout"
KINDS = (MISSED_GRASP, DROPPED_PAYLOAD, STALLED, LOCAL_TIMEOUT)
EPS = 0.5 * C.PHYSICS_TIMESTEP  # s: durations on the step grid compare to half a step


@dataclass(frozen=True)
class Detection:
    """One detected failure: its kind, the step's time, the signals behind it, and why.

    ``signal`` holds plain floats (JSON-safe); ``t`` is on the episode's clock (a mission's
    runner time for a mission's stage).
    """

    kind: str
    t: float
    signal: Mapping[str, float]
    message: str

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"Detection.kind must be one of {KINDS}, got {self.kind!r}")
        signal = {str(k): float(v) for k, v in dict(self.signal).items()}
        bad = sorted(k for k, v in signal.items() if not math.isfinite(v))
        if bad or not math.isfinite(float(self.t)):
            raise ValueError(f"Detection {self.kind}: t={self.t} or signal {bad} not finite")
        object.__setattr__(self, "t", float(self.t))
        object.__setattr__(self, "signal", signal)
        object.__setattr__(self, "message", str(self.message))

    def to_json(self) -> dict:
        return asdict(self)  # kind, t, signal (a plain dict of floats), message

    @classmethod
    def from_json(cls, data, where: str = "detection") -> Detection:
        """The record of :meth:`to_json`; ``ValueError`` naming ``where`` when malformed."""
        keys = {"kind", "t", "signal", "message"}
        if not isinstance(data, Mapping) or set(data) != keys:
            got = sorted(data) if isinstance(data, Mapping) else type(data).__name__
            raise ValueError(
                f"{where}: a detection needs exactly the keys {sorted(keys)}, got {got}"
            )
        if not isinstance(data["signal"], Mapping):
            raise ValueError(f"{where}.signal must be a mapping of names to numbers")
        try:
            return cls(data["kind"], data["t"], data["signal"], data["message"])
        except (TypeError, ValueError) as exc:
            raise ValueError(f"{where}: {exc}") from exc


def detections_from_json(items, where: str = "detections") -> list[Detection]:
    """A list of :meth:`Detection.to_json` records (a missing list, ``None``, is empty)."""
    if items is None:
        return []
    if isinstance(items, str | bytes | Mapping) or not isinstance(items, Iterable):
        raise ValueError(f"{where} must be a list of detections, got {type(items).__name__}")
    return [Detection.from_json(d, f"{where}[{i}]") for i, d in enumerate(items)]


@dataclass(frozen=True)
class DetectionThresholds:
    """The detectors' thresholds (s, N, m); :mod:`.detectors` says what each one gates."""

    close_settle: float = 0.5  # s of commanded closure before a grasp is judged
    min_pad_force: float = C.GRASP_MIN_PAD_FORCE  # N on each pad for a grasp that holds
    width_margin: float = 0.01  # m: pads nearer than the expected width less this are past it
    confirm: float = 0.1  # s a missed grasp, or a closing past the width, must last
    vanish_force: float = 0.05  # N: both pads below this read nothing held
    drop_window: float = 0.2  # s both pads must read nothing for a dropped payload
    stall_window: float = 3.0  # s without progress towards the goal for a stall
    stall_progress: float = 0.05  # m the TCP's distance to the goal must shrink by
    arrive_radius: float = 0.15  # m: a TCP this near its goal has arrived (no stall after)

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
                raise ValueError(
                    f"DetectionThresholds.{f.name} must be a positive finite number, got {value!r}"
                )
        if self.vanish_force >= self.min_pad_force:
            raise ValueError(
                f"DetectionThresholds.vanish_force ({self.vanish_force} N) must be below "
                f"min_pad_force ({self.min_pad_force} N)"
            )


DEFAULT_THRESHOLDS = DetectionThresholds()


def _vector(value, name: str) -> np.ndarray | None:
    if value is None:
        return None
    v = np.asarray(value, dtype=float)
    if v.shape != (3,) or not np.all(np.isfinite(v)):
        raise ValueError(f"SkillExpectation.{name} must be a finite (3,) point, got {value!r}")
    return v


@dataclass(frozen=True)
class SkillExpectation:
    """What the executor knows of a local skill before it runs (never the simulator's state).

    ``width``: the object's width across the pads (None: no object to grasp or hold);
    ``goal``: the TCP goal of its interaction region (None: no stall detection);
    ``holding``: it starts with that object held and closure commanded.
    """

    t0: float  # s, when the skill starts on the episode's clock
    budget: float  # s the skill may run
    width: float | None = None  # m
    goal: np.ndarray | None = None  # (3,) world
    holding: bool = False

    def __post_init__(self) -> None:
        if not (math.isfinite(self.t0) and math.isfinite(self.budget) and self.budget > 0):
            raise ValueError(
                f"SkillExpectation: t0 ({self.t0}) must be finite and budget ({self.budget}) "
                f"a positive finite number of s"
            )
        if self.width is not None and not (math.isfinite(self.width) and self.width > 0):
            raise ValueError(f"SkillExpectation.width must be a positive width, got {self.width}")
        object.__setattr__(self, "goal", _vector(self.goal, "goal"))


def expectation_of(layout: SceneLayout, t0: float, budget: float) -> SkillExpectation:
    """The expectation of ``layout``'s skill: the grasped or held object's width across the
    pads (twice its extent's ``grip_half_width``) and the interaction goal's TCP point, both
    read off the layout (the sampled scene, or a Scene Graph's view of it)."""
    held = layout.held_id or layout.target_id
    width = 2.0 * G.extent(layout.asset(held)).grip_half_width if held else None
    goal = interaction_goal(layout).tcp_pos
    return SkillExpectation(float(t0), float(budget), width, goal, layout.held_id is not None)


class Detector:
    """One failure kind (dm_control style: a small interface, several implementations).

    ``update(signals)`` returns a :class:`Detection` the first time the kind's condition
    holds and None otherwise (also after it fired); ``reset()`` starts over.
    """

    kind = ""

    def __init__(
        self,
        expect: SkillExpectation,
        thresholds: DetectionThresholds = DEFAULT_THRESHOLDS,
        params: UAMParams = DEFAULT_PARAMS,
    ) -> None:
        self.expect, self.th, self.params = expect, thresholds, params
        self.reset()

    def reset(self) -> None:
        self.fired = False
        self._start()

    def update(self, sig) -> Detection | None:
        if self.fired:
            return None
        found = self._check(sig)
        self.fired = found is not None
        return found

    def _start(self) -> None:
        """Clear the detector's own state."""

    def _check(self, sig) -> Detection | None:
        raise NotImplementedError


class FailureMonitor:
    """Runs detectors of distinct kinds on each step's signals and keeps what they raised."""

    def __init__(self, detectors: Sequence[Detector]) -> None:
        kinds = [d.kind for d in detectors]
        if len(set(kinds)) != len(kinds):
            raise ValueError(f"FailureMonitor: detector kinds repeat: {kinds}")
        self.detectors = tuple(detectors)
        self.detections: list[Detection] = []

    def reset(self) -> None:
        for d in self.detectors:
            d.reset()
        self.detections = []

    def update(self, sig) -> list[Detection]:
        """Feed one step's :class:`~pipeline.sim.onboard.OnboardSignals`; the new detections."""
        new = [found for d in self.detectors if (found := d.update(sig)) is not None]
        self.detections.extend(new)
        return new

    def first(self, kind: str) -> Detection | None:
        """The detection of ``kind`` (each kind fires at most once), None when it did not."""
        if kind not in KINDS:
            raise ValueError(f"unknown detection kind {kind!r} (known: {KINDS})")
        return next((d for d in self.detections if d.kind == kind), None)
