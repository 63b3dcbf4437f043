"""Object-relative interaction goals derived from a sampled layout (paper, section IV).

"It then derives an object-relative interaction goal from the sampled
configuration and language instruction": for each skill, where the tool
centre point (TCP) must go, from which direction, with which wrist roll, and
what the gripper does there.  The expert planner turns an
:class:`InteractionGoal` into whole-body references.  Pure numpy.

Gripper frames (``pipeline/robot/params.py``): the fingers close along the
wrist's y axis, joint 3 rolls about the forearm.  A *side* approach points the
forearm horizontally at the object (wrist x up at theta_3 = 0), a *top*
approach points it straight down (wrist x along the base heading).  The
closing axis is then ``cos(theta_3) * left - sin(theta_3) * wrist_x``, so
theta_3 = pi/2 in the side pose turns a vertically held bottle horizontal
with its mouth towards the base's left; the watering skill rolls on to
``POUR_THETA3``, past horizontal, so the mouth tips down into the pot.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from pipeline.scene.layout import SceneLayout
from pipeline.tasks import geometry as G
from pipeline.tasks.skills import SkillSpec, check_layout, skill_spec

STANDOFF = 0.10  # m, pre-interaction TCP distance back along the approach
LIFT = 0.10  # m, TCP rise after a grasp or release
SIDE_CLEARANCE = 0.04  # m, TCP above the support for a side grasp (palm half height + margin)
TOP_CLEARANCE = 0.028  # m, TCP above the support for a top grasp (pad half height + margin)
POUR_CLEARANCE = 0.08  # m, horizontal bottle's axis above the pot rim, beyond its radius
MAX_POUR_OFFSET = 0.15  # m, TCP to the bottle mouth at most (the pour keeps it over the pot)
# the mouth lands this fraction of the pot's radius beyond its centre (still well inside
# the rim), which brings the TCP that much closer to the centre the predicate measures
POUR_MOUTH_PAST = 0.5
RELEASE_CLEARANCE = 0.05  # m, held object's lowest point above the receptacle rim
# rad, the pour's wrist roll: 0.08 past horizontal, so a learned policy's joint error
# (about 0.09 rad) still clears the predicate's pi/2 - 0.03 (0.11 rad of margin, was 0.03);
# 0.099 rad below the joint's upper limit (1.75 rad)
POUR_THETA3 = math.pi / 2 + 0.08
_UP = np.array([0.0, 0.0, 1.0])


@dataclass(frozen=True)
class InteractionGoal:
    """Where and how the gripper interacts with the task objects (world frame)."""

    skill: str
    target_id: str
    receptacle_id: str | None
    approach: str  # "side" (forearm horizontal) or "top" (forearm pointing down)
    tcp_pos: np.ndarray  # (3,) TCP at the interaction
    pre_pos: np.ndarray  # (3,) TCP before it, ``standoff`` back along the approach
    post_pos: np.ndarray  # (3,) TCP after it (lifted / retreated)
    approach_dir: np.ndarray  # (3,) unit direction of the TCP's motion into the goal
    closing_axis: np.ndarray  # (3,) unit axis the fingers close along at the goal
    base_yaw: float  # heading the base faces during the interaction
    theta3: float  # wrist-roll target at the goal
    grip_close: bool  # gripper command at the end of the interaction
    standoff: float = STANDOFF

    def __post_init__(self) -> None:
        if self.approach not in ("side", "top"):
            raise ValueError(f"InteractionGoal: approach {self.approach!r} not 'side' or 'top'")
        for name in ("tcp_pos", "pre_pos", "post_pos", "approach_dir", "closing_axis"):
            v = np.asarray(getattr(self, name), dtype=float)
            if v.shape != (3,) or not np.all(np.isfinite(v)):
                raise ValueError(f"InteractionGoal.{name} must be a finite (3,) vector, got {v}")
            object.__setattr__(self, name, v)
        for name in ("approach_dir", "closing_axis"):
            if abs(np.linalg.norm(getattr(self, name)) - 1.0) > 1e-6:
                raise ValueError(f"InteractionGoal.{name} must be a unit vector")


def _heading(layout: SceneLayout, point: np.ndarray) -> float:
    """Yaw from the UAM's initial position towards ``point`` (initial yaw if on top)."""
    d = np.asarray(point, dtype=float)[:2] - np.asarray(layout.uam.pos[:2], dtype=float)
    return float(math.atan2(d[1], d[0])) if np.hypot(*d) > 1e-6 else float(layout.uam.yaw)


def _frame(yaw: float) -> tuple[np.ndarray, np.ndarray]:
    """(forward, left) horizontal unit vectors of heading ``yaw``."""
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([c, s, 0.0]), np.array([-s, c, 0.0])


def closing_axis(yaw: float, theta3: float, approach: str) -> np.ndarray:
    """World axis the fingers close along for a base heading, wrist roll and approach."""
    forward, left = _frame(yaw)
    wrist_x = _UP if approach == "side" else forward
    return math.cos(theta3) * left - math.sin(theta3) * wrist_x


def wrap_half_turn(a: float) -> float:
    """Wrap an axis angle (defined modulo pi) to [-pi/2, pi/2)."""
    return float((a + math.pi / 2) % math.pi - math.pi / 2)


def _goal(
    spec: SkillSpec,
    layout: SceneLayout,
    approach: str,
    tcp,
    yaw: float,
    theta3: float,
    post,
    grip_close: bool,
) -> InteractionGoal:
    forward, _ = _frame(yaw)
    direction = forward if approach == "side" else -_UP
    tcp = np.asarray(tcp, dtype=float)
    return InteractionGoal(
        skill=spec.name,
        target_id=layout.target_id,
        receptacle_id=layout.receptacle_id,
        approach=approach,
        tcp_pos=tcp,
        pre_pos=tcp - STANDOFF * direction,
        post_pos=np.asarray(post, dtype=float),
        approach_dir=direction,
        closing_axis=closing_axis(yaw, theta3, approach),
        base_yaw=yaw,
        theta3=theta3,
        grip_close=grip_close,
    )


def _grasp_goal(spec: SkillSpec, layout: SceneLayout) -> InteractionGoal:
    obj = layout.asset(layout.target_id)
    c, top = G.centre(obj), G.support_top_z(layout, obj)
    yaw = _heading(layout, c)
    if obj.category == "bottle":  # side grasp, forearm horizontal, pads on the body
        tcp = np.array([c[0], c[1], max(G.grasp_z(obj), top + SIDE_CLEARANCE)])
        return _goal(spec, layout, "side", tcp, yaw, 0.0, tcp + LIFT * _UP, True)
    # top-down grasp closing across the block's local y (the scene's grip axis):
    # closing_axis() points along yaw + theta3 + pi/2, local y along block_yaw + pi/2
    theta3 = wrap_half_turn(G.yaw_of(obj.pose.quat) - yaw)
    tcp = np.array([c[0], c[1], max(G.grasp_z(obj), top + TOP_CLEARANCE)])
    return _goal(spec, layout, "top", tcp, yaw, theta3, tcp + LIFT * _UP, True)


def _pour_goal(spec: SkillSpec, layout: SceneLayout) -> InteractionGoal:
    bottle, pot = layout.asset(layout.target_id), layout.asset(layout.receptacle_id)
    c = G.centre(pot)
    yaw = _heading(layout, c)
    forward, left = _frame(yaw)
    ext = G.extent(bottle)
    mouth = min(max(ext.top - ext.grasp_z, 0.0), MAX_POUR_OFFSET)  # TCP to the bottle's top
    z = G.top_z(pot) + G.radius(bottle) + POUR_CLEARANCE
    theta3 = POUR_THETA3  # bottle axis: sin(theta3) * left + cos(theta3) * up (tipped down)
    past = POUR_MOUTH_PAST * G.radius(pot)  # the mouth past the centre, away from the TCP
    offset = max(mouth * math.sin(theta3) - past, 0.0)
    tcp = np.array([c[0], c[1], z]) - offset * left
    return _goal(spec, layout, "side", tcp, yaw, theta3, tcp - STANDOFF * forward, True)


def _release_goal(spec: SkillSpec, layout: SceneLayout) -> InteractionGoal:
    obj, rec = layout.asset(layout.target_id), layout.asset(layout.receptacle_id)
    c = G.centre(rec)
    yaw = _heading(layout, c)
    ext = G.extent(obj)  # held at its grasp point: the bottom hangs this far below the TCP
    below = ext.grasp_z - ext.bottom
    approach = "side" if obj.category == "bottle" else "top"
    tcp = np.array([c[0], c[1], G.top_z(rec) + below + RELEASE_CLEARANCE])
    return _goal(spec, layout, approach, tcp, yaw, 0.0, tcp + LIFT * _UP, False)


def interaction_goal(layout: SceneLayout, skill: str | None = None) -> InteractionGoal:
    """The interaction goal of ``skill`` (default: the layout's task) on ``layout``.

    * grasp: TCP at the object's centre at a graspable height; side approach
      for the bottle (forearm horizontal, pointing at it), top-down for
      blocks with the fingers closing across the block's local y (its grip axis);
    * water: pour pose with theta_3 = ``POUR_THETA3`` (past pi/2), TCP above the pot rim, the
      mouth over the pot ``POUR_MOUTH_PAST`` of its radius beyond the centre (so the TCP is
      that much nearer the centre the predicate measures);
    * store / discard: release pose above the box / bin centre.
    """
    spec = skill_spec(skill or layout.task)
    check_layout(layout, spec)
    if spec.predicate == "grasp":
        return _grasp_goal(spec, layout)
    if spec.predicate == "water":
        return _pour_goal(spec, layout)
    return _release_goal(spec, layout)
