"""The phase sequence of each local skill: rest poses by IK, collision groups, grip events.

Each skill is a chain of whole-body rest poses (solved by :mod:`.ik`) joined
by :class:`~.phases.PhaseSpec` s (paper, Sec. IV: "approach, pre-grasp,
grasp and close, lift, and the task's continuation"):

* grasp (bottle: side, forearm horizontal; blocks: top-down, wrist rolled
  onto the grip axis): approach -> pre-grasp (``standoff`` back along the
  approach), reach straight in, close (dwell), lift, retreat;
* water: approach -> pour pose (TCP ``pour_offset`` from the pot centre,
  theta_3 rolling to the pour roll on the way), pour (dwell > 3 s), retreat with the
  wrist rolling back;
* store / discard: approach -> pre-release above the receptacle, lower,
  release (dwell, gripper open), lift clear, retreat.

Held objects are carried in the side pose (forearm horizontal, object
upright) and count as part of the robot (spheres on the wrist).  Collision
groups per phase: the base keeps ``margins.body`` from the static scene,
links and gripper ``margins.arm``, the gripper only ``margins.support``
from the prim it works on during fine motion; every robot sphere keeps
``margins.object`` from distractors; the target is excluded only for the
wrist, palm and fingers from the moment they go in for the grasp.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from pipeline.expert.obstacles import (
    CollisionGroup,
    SphereSets,
    asset_scene,
    groups_of,
    rest_slack,
    static_scene,
)
from pipeline.expert.phases import MotionLimits, PhaseSpec
from pipeline.planning.ik import IKError, RestPose, solve_ik
from pipeline.planning.sdf import SceneGeometry
from pipeline.robot.params import UAMParams
from pipeline.scene.layout import SceneLayout
from pipeline.tasks.goals import InteractionGoal

EMPTY = SceneGeometry()
GRASP_YAW_OFFSETS = (0.0, 0.2, -0.2, 0.4, -0.4)  # rad, headings tried for a blocked side grasp


@dataclass(frozen=True)
class Margins:
    """Clearances (m) the optimiser keeps (see the module doc)."""

    body: float = 0.06
    arm: float = 0.03
    support: float = 0.008
    object: float = 0.03
    held: float = 0.02


@dataclass(frozen=True, eq=False)
class Scenes:
    """The obstacle sets of one layout."""

    static: SceneGeometry  # every static prim but the working support
    support: SceneGeometry  # the prim the interaction object rests on
    distractors: SceneGeometry  # resting assets other than target / receptacle
    target: SceneGeometry  # the grasp target while it rests (else empty)
    receptacle: SceneGeometry  # pot / box / bin (else empty)

    @classmethod
    def of(cls, layout: SceneLayout, facing: float | None = None) -> Scenes:
        """The layout's obstacle sets; round assets' boxes face heading ``facing``."""
        inter = layout.receptacle_id if layout.held_id else layout.target_id
        support = layout.asset(inter).support
        task_ids = {layout.target_id, layout.receptacle_id, layout.held_id}
        others = [a.instance_id for a in layout.assets if a.instance_id not in task_ids]
        resting_target = [] if layout.held_id else [layout.target_id]
        rec = [layout.receptacle_id] if layout.receptacle_id else []
        return cls(
            static_scene(layout, exclude=[support]),
            static_scene(layout, exclude=[s.name for s in layout.static if s.name != support]),
            asset_scene(layout, others, facing),
            asset_scene(layout, resting_target, facing),
            asset_scene(layout, rec, facing),
        )


@dataclass(frozen=True, eq=False)
class SkillContext:
    """Everything the phase builders read."""

    layout: SceneLayout
    goal: InteractionGoal
    params: UAMParams  # the robot (the IK's arm geometry)
    free_params: UAMParams  # planning spheres without a held object
    held_params: UAMParams  # planning spheres with the target held
    free: SphereSets  # index sets of ``free_params``
    held: SphereSets  # index sets of ``held_params``
    scenes: Scenes
    margins: Margins
    transit: MotionLimits
    fine: MotionLimits
    transit_pieces: int


def transit_groups(ctx: SkillContext, sets: SphereSets, target: bool):
    """Groups of a free-space motion: everything, the resting target too if ``target``."""
    m, sc = ctx.margins, ctx.scenes
    arm = sets.arm + sets.gripper
    return groups_of(
        [
            ("static/body", sc.static, sets.body, m.body),
            ("static/arm", sc.static, arm, m.arm),
            ("static/held", sc.static, sets.held, m.held),
            ("support/body", sc.support, sets.body, m.body),
            ("support/arm", sc.support, arm, m.arm),
            ("support/held", sc.support, sets.held, m.held),
            ("distractors", sc.distractors, sets.all, m.object),
            ("target", sc.target if target else EMPTY, sets.robot, m.object),
            ("receptacle/robot", sc.receptacle, sets.robot, m.object),
            ("receptacle/held", sc.receptacle, sets.held, m.held),
        ]
    )


def contact_groups(ctx: SkillContext, sets: SphereSets, target: bool, held_support: bool):
    """Groups of fine motion at the support: the gripper may come close to it (and the target)."""
    m, sc = ctx.margins, ctx.scenes
    return groups_of(
        [
            ("static/body", sc.static, sets.body, m.body),
            ("static/arm", sc.static, sets.arm + sets.gripper, m.arm),
            ("support/body", sc.support, sets.body, m.body),
            ("support/arm", sc.support, sets.arm, m.arm),
            ("support/gripper", sc.support, sets.gripper, m.support),
            ("support/held", sc.support if held_support else EMPTY, sets.held, m.held),
            ("distractors", sc.distractors, sets.all, m.object),
            ("target/arm", sc.target if target else EMPTY, sets.body + sets.arm, m.object),
        ]
    )


def _forward(yaw: float) -> np.ndarray:
    return np.array([math.cos(yaw), math.sin(yaw), 0.0])


def retreat_pose(pose: RestPose, back: float, up: float) -> RestPose:
    """``pose`` moved ``back`` m against its heading and ``up`` m."""
    return pose.moved(-back * _forward(pose.yaw) + np.array([0.0, 0.0, up]))


def chain_yaws(poses: list[RestPose]) -> list[RestPose]:
    """Unwrap the yaws of consecutive rest poses (each within pi of the previous one)."""
    out = [poses[0]]
    for p in poses[1:]:
        prev = out[-1].yaw
        out.append(RestPose(p.pos, prev + math.remainder(p.yaw - prev, 2 * math.pi), p.theta))
    return out


def _turned(goal: InteractionGoal, dyaw: float) -> InteractionGoal:
    """A side-grasp goal approached from a heading turned by ``dyaw`` about the object."""
    yaw = goal.base_yaw + dyaw
    a = _forward(yaw)
    return replace(
        goal,
        base_yaw=yaw,
        approach_dir=a,
        pre_pos=goal.tcp_pos - goal.standoff * a,
        closing_axis=np.array([-a[1], a[0], 0.0]),
    )


def _grasp_poses_for(ctx: SkillContext, g: InteractionGoal) -> dict[str, RestPose]:
    yaw = g.base_yaw if g.approach == "top" else None
    return {
        name: solve_ik(
            ctx.params, tcp, g.approach_dir, g.theta3, yaw=yaw, name=f"{name} of {g.target_id}"
        )
        for name, tcp in (("pre", g.pre_pos), ("grasp", g.tcp_pos), ("lift", g.post_pos))
    }


def grasp_poses(ctx: SkillContext) -> dict[str, RestPose]:
    """Pre-grasp, grasp and lifted rest poses of a grasp goal.

    A side grasp whose pre-grasp or grasp pose misses a margin (a distractor
    next to the approach line) is retried from headings turned by
    :data:`GRASP_YAW_OFFSETS`; the first clear one, else the best, is used.
    """
    offsets = GRASP_YAW_OFFSETS if ctx.goal.approach == "side" else (0.0,)
    checks = (
        ("pre", transit_groups(ctx, ctx.free, target=True)),
        ("grasp", contact_groups(ctx, ctx.free, target=True, held_support=False)),
    )
    best, best_slack = None, -math.inf
    for dyaw in offsets:
        poses = _grasp_poses_for(ctx, _turned(ctx.goal, dyaw) if dyaw else ctx.goal)
        slack = min(
            rest_slack(groups, ctx.free_params, poses[k].pos, poses[k].yaw, poses[k].theta)[0]
            for k, groups in checks
        )
        if slack >= 0.0:
            return poses
        if slack > best_slack:
            best, best_slack = poses, slack
    return best


def carry_theta1(layout: SceneLayout) -> float:
    """Joint 1 of the carried side pose: the start's, kept in a comfortable range."""
    return float(np.clip(layout.uam.theta[0], 0.35, 0.75))


def pour_tcp(goal: InteractionGoal, pot_xy, max_offset: float) -> np.ndarray:
    """The goal's pour TCP pulled horizontally to within ``max_offset`` of the pot centre."""
    c = np.array([pot_xy[0], pot_xy[1], goal.tcp_pos[2]])
    d = goal.tcp_pos - c
    r = math.hypot(d[0], d[1])
    return c + d * (min(1.0, max_offset / r) if r > 1e-9 else 1.0)


def release_poses(ctx: SkillContext, step: float = 0.02, max_raise: float = 0.3):
    """Pre-release (``LIFT`` above), release and post-release rest poses.

    The object is carried in the side pose; the release TCP starts at the
    goal and is raised in ``step`` s until the base and arm keep their
    margins there (e.g. the base clear of the table beside a trash bin).
    Raises :class:`IKError` if nothing up to ``max_raise`` is clear.
    """
    g, p = ctx.goal, ctx.params
    t1, a = carry_theta1(ctx.layout), _forward(g.base_yaw)
    groups = transit_groups(ctx, ctx.held, target=False)
    up = np.array([0.0, 0.0, 1.0])
    where = f"over {g.receptacle_id}"
    for k in range(round(max_raise / step) + 1):
        tcp = g.tcp_pos + k * step * up
        pose = solve_ik(p, tcp, a, 0.0, theta1=t1, name=f"release {where}")
        slack, group, obstacle = rest_slack(groups, ctx.held_params, pose.pos, pose.yaw, pose.theta)
        if slack >= 0.0:
            break
    else:
        raise IKError(
            f"release {where}: no clear release height within {max_raise} m above the goal "
            f"({group} misses its margin by {-slack:.3f} m at {obstacle!r})"
        )
    lift = g.post_pos - g.tcp_pos
    return {
        "pre": solve_ik(p, tcp + lift, a, 0.0, theta1=t1, name=f"pre-release {where}"),
        "release": pose,
        "post": solve_ik(p, tcp + lift, a, 0.0, theta1=t1, name=f"post-release {where}"),
    }


def phase(
    ctx: SkillContext,
    name: str,
    start: RestPose,
    end: RestPose,
    kind: str,
    groups: tuple[CollisionGroup, ...],
    dwell: float | None = None,
) -> PhaseSpec:
    """A :class:`PhaseSpec` with the transit or fine limits (``kind``)."""
    if kind not in ("transit", "fine"):
        raise ValueError(f"phase {name!r}: kind must be 'transit' or 'fine', got {kind!r}")
    lim = ctx.transit if kind == "transit" else ctx.fine
    n = ctx.transit_pieces if kind == "transit" and dwell is None else 1
    return PhaseSpec(name, start, end, lim, groups, n_pieces=n, dwell=dwell)
