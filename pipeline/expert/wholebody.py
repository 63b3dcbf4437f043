"""The whole-body expert planner of the supervision pipeline (paper, Sec. IV and V-C).

"A whole-body planner generates coordinated aerial-base, arm, and gripper
references under motion, joint, continuity, and collision constraints":
:func:`plan_skill` turns a sampled layout and its
:class:`~pipeline.tasks.goals.InteractionGoal` into a :class:`WholeBodyPlan`
- a chain of phases (:mod:`.sequences` per skill, built from the rest poses,
collision groups and limits of :mod:`.skillphases`), each one joint MINCO problem over
base position (s = 4), yaw and the three arm joints (s = 2) with free
waypoints and optimised durations (:mod:`.phases`), so the arm reaches while
the base flies, separated by whole-body rest poses from the IK of
:mod:`.ik`, plus timed gripper events.  The plan is a reference source for
the episode runner: :meth:`WholeBodyPlan.reference` gives the flat-output
reference (position to jerk, yaw and rate, joints and rates, gripper) at any
time.  Everything is deterministic: no randomness is used.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from pipeline.expert.obstacles import planning_params
from pipeline.expert.phases import MotionProfile, PhaseOptions, PlannedPhase, solve_phase
from pipeline.expert.sequences import SEQUENCES, Step
from pipeline.expert.skillphases import Margins, Scenes, SkillContext
from pipeline.planning.collision import sphere_centers
from pipeline.planning.ik import RestPose
from pipeline.robot.params import DEFAULT_PARAMS, UAMParams
from pipeline.robot.state import WholeBodyReference
from pipeline.scene.layout import SceneLayout
from pipeline.tasks.goals import InteractionGoal
from pipeline.tasks.skills import check_layout, skill_spec

# free flight, and the motions at an object: the base pitches with its acceleration and a
# forward-mounted gripper dips with it (0.25 m/s^2 tilts the base 1.5 deg: 1 cm at the TCP)
TRANSIT = MotionProfile(0.6, 0.6, 0.1, 0.8, 0.8, joint_rate_fraction=0.5)
FINE = MotionProfile(0.15, 0.25, 0.03, 0.3, 0.3, joint_rate_fraction=0.3)


@dataclass(frozen=True)
class PlanOptions:
    """Limits, margins, timings and solver settings of the expert planner.

    ``transit`` bounds free flight, ``fine`` the gentle motions at the object
    (:data:`TRANSIT`, :data:`FINE`).  Times are seconds, distances metres.
    """

    transit: MotionProfile = TRANSIT
    fine: MotionProfile = FINE
    margins: Margins = field(default_factory=Margins)
    transit_pieces: int = 3
    close_time: float = 0.9
    release_time: float = 0.9
    pour_time: float = 3.8
    settle_time: float = 0.6
    retreat_back: float = 0.25
    retreat_up: float = 0.08
    pour_offset: float = 0.10
    phase: PhaseOptions = field(default_factory=PhaseOptions)

    def __post_init__(self) -> None:
        for name in ("close_time", "release_time", "pour_time", "settle_time", "pour_offset"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
                raise ValueError(f"PlanOptions.{name} must be positive, got {v!r}")
        for name in ("retreat_back", "retreat_up"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v >= 0):
                raise ValueError(f"PlanOptions.{name} must be >= 0, got {v!r}")
        if not (isinstance(self.transit_pieces, int) and self.transit_pieces >= 1):
            raise ValueError(f"PlanOptions.transit_pieces must be >= 1, got {self.transit_pieces}")


@dataclass(frozen=True)
class GripEvent:
    """At ``time`` the gripper command switches to closed (``close``) or open."""

    time: float
    close: bool
    phase: str

    def __post_init__(self) -> None:
        if not (math.isfinite(self.time) and self.time >= 0):
            raise ValueError(f"GripEvent of phase {self.phase!r}: bad time {self.time!r}")


@dataclass(frozen=True, eq=False)
class WholeBodyPlan:
    """A planned local skill: phases on one clock, gripper events, payload changes.

    ``payload`` lists (time, kg) changes of the carried mass for the
    controller's feed-forward (a grasped object from the lift on, none
    after a release).
    """

    skill: str
    phases: tuple[PlannedPhase, ...]
    events: tuple[GripEvent, ...]
    grip0: bool
    payload: tuple[tuple[float, float], ...]
    goal: InteractionGoal
    poses: dict[str, RestPose]

    def __post_init__(self) -> None:
        if not self.phases:
            raise ValueError("WholeBodyPlan needs at least one phase")
        starts = np.array([p.t0 for p in self.phases])
        object.__setattr__(self, "_starts", starts)

    @property
    def duration(self) -> float:
        last = self.phases[-1]
        return last.t0 + last.duration

    @property
    def feasible(self) -> bool:
        """Every phase passed the dense feasibility and clearance check."""
        return all(p.report.ok for p in self.phases)

    def problems(self) -> list[str]:
        """Violations of the dense check, each prefixed with its phase."""
        return [f"{p.name}: {msg}" for p in self.phases for msg in p.report.problems()]

    def phase_at(self, t: float) -> PlannedPhase:
        i = int(
            np.clip(np.searchsorted(self._starts, t, side="right") - 1, 0, len(self.phases) - 1)
        )
        return self.phases[i]

    def grip_at(self, t) -> np.ndarray:
        """Gripper command (1 = close) at times ``t`` (array or scalar)."""
        t = np.asarray(t, dtype=float)
        g = np.full(t.shape, 1.0 if self.grip0 else 0.0)
        for e in self.events:
            g = np.where(t >= e.time, 1.0 if e.close else 0.0, g)
        return g

    def sample_times(self, t) -> dict[str, np.ndarray]:
        """References at times ``t`` (clipped to the plan), as arrays over ``t``."""
        t = np.clip(np.asarray(t, dtype=float).reshape(-1), 0.0, self.duration)
        idx = np.clip(np.searchsorted(self._starts, t, side="right") - 1, 0, len(self.phases) - 1)
        out = {
            k: np.zeros((t.size, 3)) for k in ("pos", "vel", "acc", "jerk", "theta", "theta_dot")
        }
        out["yaw"], out["yaw_rate"] = np.zeros(t.size), np.zeros(t.size)
        for i, p in enumerate(self.phases):
            sel = idx == i
            if not sel.any():
                continue
            tl = np.clip(t[sel] - p.t0, 0.0, p.duration)
            for k, o in (("pos", 0), ("vel", 1), ("acc", 2), ("jerk", 3)):
                out[k][sel] = p.base.evaluate(tl, o)
            out["yaw"][sel], out["yaw_rate"][sel] = (
                p.yaw.evaluate(tl)[:, 0],
                p.yaw.evaluate(tl, 1)[:, 0],
            )
            out["theta"][sel], out["theta_dot"][sel] = p.arm.evaluate(tl), p.arm.evaluate(tl, 1)
        out["grip"] = self.grip_at(t)
        out["t"] = t
        return out

    def sample(self, dt: float) -> dict[str, np.ndarray]:
        """References every ``dt`` seconds from 0 to the end (inclusive)."""
        if not (math.isfinite(dt) and dt > 0):
            raise ValueError(f"sampling step must be positive, got {dt}")
        return self.sample_times(np.arange(round(self.duration / dt) + 1) * dt)

    def reference(self, t: float, state=None) -> WholeBodyReference:
        """The whole-body reference at time ``t`` (a runner reference source)."""
        if not math.isfinite(t):
            raise ValueError(f"reference time must be finite, got {t}")
        s = self.sample_times([t])
        return WholeBodyReference(
            pos=s["pos"][0],
            vel=s["vel"][0],
            acc=s["acc"][0],
            jerk=s["jerk"][0],
            yaw=float(s["yaw"][0]),
            yaw_rate=float(s["yaw_rate"][0]),
            theta=s["theta"][0],
            theta_dot=s["theta_dot"][0],
            grip_close=float(s["grip"][0]),
        )

    __call__ = reference

    def arrays(self) -> dict[str, np.ndarray]:
        """The plan as plain arrays (coefficients, durations, events): for records and tests."""
        out: dict[str, np.ndarray] = {
            "phase_name": np.array([p.name for p in self.phases]),
            "phase_t0": np.array([p.t0 for p in self.phases]),
            "event_time": np.array([e.time for e in self.events]),
            "event_close": np.array([e.close for e in self.events], dtype=bool),
            "payload": np.array(self.payload, dtype=float).reshape(-1, 2),
        }
        for i, p in enumerate(self.phases):
            for k in ("base", "yaw", "arm"):
                tr = getattr(p, k)
                out[f"phase{i}_{k}_coeffs"] = tr.coeffs
                out[f"phase{i}_{k}_durations"] = tr.durations
        return out


def _validate(layout, goal, params, options) -> str:
    """The predicate kind of the goal's skill, after checking the inputs agree."""
    if not isinstance(layout, SceneLayout):
        raise ValueError(f"layout must be a SceneLayout, got {type(layout).__name__}")
    if not isinstance(goal, InteractionGoal):
        raise ValueError(f"goal must be an InteractionGoal, got {type(goal).__name__}")
    if not isinstance(params, UAMParams) or not isinstance(options, PlanOptions):
        raise ValueError("params must be UAMParams and options PlanOptions")
    spec = skill_spec(goal.skill)
    check_layout(layout, spec)
    if goal.target_id != layout.target_id or goal.receptacle_id != layout.receptacle_id:
        raise ValueError(
            f"goal is for target {goal.target_id!r} / receptacle {goal.receptacle_id!r}, the "
            f"layout's are {layout.target_id!r} / {layout.receptacle_id!r}"
        )
    if spec.target_held != (layout.held_id is not None):
        raise ValueError(f"skill {spec.name} needs held_id {'set' if spec.target_held else 'None'}")
    return spec.predicate


def _context(layout, goal, params, options) -> tuple[SkillContext, UAMParams, UAMParams]:
    free, free_sets = planning_params(params)
    held, held_sets = planning_params(params, layout.asset(goal.target_id))
    scenes = Scenes.of(layout, goal.base_yaw)
    ctx = SkillContext(
        layout,
        goal,
        params,
        free,
        held,
        free_sets,
        held_sets,
        scenes,
        options.margins,
        options.transit.limits(params),
        options.fine.limits(params),
        options.transit_pieces,
    )
    return ctx, free, held


def _check_rest(step: Step) -> None:
    """ValueError if a rest pose of the step already violates a group (unreachable goal)."""
    for pose in (step.spec.start, step.spec.end):
        centres = sphere_centers(
            step.params, pose.pos[None], np.zeros((1, 3)), [pose.yaw], pose.theta[None]
        )
        for g in step.spec.groups:
            c, _, obstacle = g.clearance_at(step.params, centres)
            if c < 0.0:
                raise ValueError(
                    f"goal unreachable: in phase {step.spec.name!r} the rest pose at base "
                    f"{np.round(pose.pos, 3).tolist()} puts {g.name} {-c:.3f} m into {obstacle!r}"
                )


def plan_skill(
    layout: SceneLayout,
    goal: InteractionGoal,
    params: UAMParams = DEFAULT_PARAMS,
    options: PlanOptions | None = None,
) -> WholeBodyPlan:
    """Plan the whole local skill of ``goal`` on ``layout`` (see the module doc).

    Raises ValueError (:class:`~.ik.IKError` for an unreachable target) for
    inconsistent inputs, a goal the arm cannot reach with the required
    approach, or a rest pose inside an obstacle.  Check ``plan.feasible``
    (the dense pre-commit check of every phase, paper Sec. V-C) before
    executing it.
    """
    options = PlanOptions() if options is None else options
    kind = _validate(layout, goal, params, options)
    ctx, free, held = _context(layout, goal, params, options)
    steps = SEQUENCES[kind](ctx, free, held, options)
    for st in steps:
        _check_rest(st)
    phases, events, payload, t = [], [], [], 0.0
    for st in steps:
        if st.grip is not None:
            events.append(GripEvent(t, st.grip, st.spec.name))
        if st.payload is not None:
            payload.append((t, st.payload))
        phases.append(solve_phase(st.spec, st.params, options.phase, t0=t))
        t += phases[-1].duration
    poses = {p.name: p.end for p in phases}
    grip0 = bool(layout.uam.grip_closed)
    return WholeBodyPlan(
        goal.skill, tuple(phases), tuple(events), grip0, tuple(payload), goal, poses
    )
