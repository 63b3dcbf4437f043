"""The step sequence of each local skill (the phases of :mod:`.skillphases`, in order).

A :class:`Step` is a phase to solve together with the sphere model it uses
(with or without the held object) and what switches at its start: the
gripper command (a :class:`~pipeline.expert.wholebody.GripEvent`) and the
carried mass the controller's feed-forward should use.

* grasp: approach, reach, close (gripper closes), lift (payload on),
  retreat, settle;
* water: approach (the wrist rolls to the pour), pour, retreat, settle;
* store / discard: approach, lower, release (gripper opens, payload off),
  lift, retreat, settle.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from pipeline.expert.phases import PhaseSpec
from pipeline.expert.skillphases import (
    SkillContext,
    carry_theta1,
    chain_yaws,
    contact_groups,
    grasp_poses,
    phase,
    pour_tcp,
    release_poses,
    retreat_pose,
    transit_groups,
)
from pipeline.planning.ik import RestPose, solve_ik
from pipeline.robot.params import UAMParams
from pipeline.scene.layout import SceneLayout
from pipeline.tasks import geometry as G

if TYPE_CHECKING:
    from pipeline.expert.wholebody import PlanOptions


@dataclass(frozen=True, eq=False)
class Step:
    """A phase to solve, the sphere model it uses and what switches at its start."""

    spec: PhaseSpec
    params: UAMParams
    grip: bool | None = None  # gripper command from the phase start on
    payload: float | None = None  # carried mass from the phase start on


def start_pose(layout: SceneLayout) -> RestPose:
    """The UAM's initial hover of the layout as a rest pose."""
    u = layout.uam
    return RestPose(u.pos, u.yaw, u.theta)


def grasp_steps(ctx: SkillContext, free: UAMParams, held: UAMParams, opt: PlanOptions):
    """Approach the pre-grasp, reach straight in, close, lift, retreat, settle."""
    g = grasp_poses(ctx)
    start, pre, grasp, lift = chain_yaws([start_pose(ctx.layout), g["pre"], g["grasp"], g["lift"]])
    retreat = retreat_pose(lift, opt.retreat_back, opt.retreat_up)
    f, h = ctx.free, ctx.held
    at_target = contact_groups(ctx, f, target=True, held_support=False)
    away = transit_groups(ctx, h, target=False)
    mass = float(ctx.layout.asset(ctx.goal.target_id).mass)
    return [
        Step(phase(ctx, "approach", start, pre, "transit", transit_groups(ctx, f, True)), free),
        Step(phase(ctx, "reach", pre, grasp, "fine", at_target), free),
        Step(phase(ctx, "close", grasp, grasp, "fine", at_target, opt.close_time), free, True),
        Step(
            phase(ctx, "lift", grasp, lift, "fine", contact_groups(ctx, h, False, False)),
            held,
            payload=mass,
        ),
        Step(phase(ctx, "retreat", lift, retreat, "transit", away), held),
        Step(phase(ctx, "settle", retreat, retreat, "fine", away, opt.settle_time), held),
    ]


def water_steps(ctx: SkillContext, free: UAMParams, held: UAMParams, opt: PlanOptions):
    """Approach the pour pose (the wrist rolls past pi/2 on the way), pour, retreat, settle."""
    g, rec = ctx.goal, ctx.layout.asset(ctx.goal.receptacle_id)
    tcp = pour_tcp(g, G.centre(rec)[:2], opt.pour_offset)
    fwd = np.array([math.cos(g.base_yaw), math.sin(g.base_yaw), 0.0])
    t1 = carry_theta1(ctx.layout)
    pour = solve_ik(ctx.params, tcp, fwd, g.theta3, theta1=t1, name=f"pour over {rec.instance_id}")
    start, pour = chain_yaws([start_pose(ctx.layout), pour])
    back = retreat_pose(pour, opt.retreat_back, opt.retreat_up)
    back = back.moved(theta=(*back.theta[:2], 0.0))
    grp = transit_groups(ctx, ctx.held, target=False)
    return [
        Step(phase(ctx, "approach", start, pour, "transit", grp), held),
        Step(phase(ctx, "pour", pour, pour, "fine", grp, opt.pour_time), held),
        Step(phase(ctx, "retreat", pour, back, "transit", grp), held),
        Step(phase(ctx, "settle", back, back, "fine", grp, opt.settle_time), held),
    ]


def release_steps(ctx: SkillContext, free: UAMParams, held: UAMParams, opt: PlanOptions):
    """Approach above the receptacle, lower, release, lift clear, retreat, settle."""
    r = release_poses(ctx)
    start, pre, rel, post = chain_yaws([start_pose(ctx.layout), r["pre"], r["release"], r["post"]])
    retreat = retreat_pose(post, opt.retreat_back, opt.retreat_up)
    carry, empty = transit_groups(ctx, ctx.held, False), transit_groups(ctx, ctx.free, False)
    return [
        Step(phase(ctx, "approach", start, pre, "transit", carry), held),
        Step(phase(ctx, "lower", pre, rel, "fine", carry), held),
        Step(phase(ctx, "release", rel, rel, "fine", empty, opt.release_time), free, False, 0.0),
        Step(phase(ctx, "lift", rel, post, "fine", empty), free),
        Step(phase(ctx, "retreat", post, retreat, "transit", empty), free),
        Step(phase(ctx, "settle", retreat, retreat, "fine", empty, opt.settle_time), free),
    ]


SEQUENCES = {
    "grasp": grasp_steps,
    "water": water_steps,
    "store": release_steps,
    "discard": release_steps,
}
"""Step builder per predicate kind of :data:`pipeline.tasks.skills.PREDICATE_KINDS`."""
