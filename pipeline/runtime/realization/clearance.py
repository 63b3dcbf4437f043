"""Clearance of the UAM from the scene, for the runtime's dense check before commitment.

Two parts:

* the base body (hull and rotors: the spheres on body ``base``) against the
  static scene, at the runtime's ``limits.clearance``.  Those spheres sit at
  fixed offsets in the base frame, so their centres are ``p + R(acc, psi) l``
  with the flat attitude of :func:`pipeline.robot.flatness.flat_rotation`
  and no arm kinematics: the same distances as
  :func:`pipeline.planning.collision.clearances` on the body spheres (a test
  compares them), several times faster.  :func:`with_clearance` adds it to a
  :class:`~pipeline.planning.feasibility.FeasibilityReport`;
* the whole body (links, wrist, palm, fingers and a held object) against the
  skill's obstacle groups, a :class:`~pipeline.runtime.realization.envelope.SkillEnvelope`
  (what the expert keeps in every phase of the skill: the gripper may come
  close to the support and touch the grasp target, nothing else), with arm
  kinematics.  :func:`with_envelope` adds one check per group.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from pipeline.planning.collision import local_spheres, sphere_centers
from pipeline.planning.feasibility import FeasibilityReport, LimitCheck
from pipeline.planning.sdf import SceneGeometry
from pipeline.robot import flatness
from pipeline.robot.params import UAMParams


class BodySpheres:
    """The collision spheres of ``params`` (all on the base body) at their fixed offsets."""

    def __init__(self, params: UAMParams) -> None:
        bodies = {s.body for s in params.collision_spheres}
        if bodies != {"base"}:
            raise ValueError(f"BodySpheres: only base-body spheres, got bodies {sorted(bodies)}")
        self.local = local_spheres(params, np.zeros(3))[0]  # (S, 3), independent of theta
        self.radii = np.array([s.radius for s in params.collision_spheres])

    def clearance(self, scene: SceneGeometry, pos, acc, yaw) -> np.ndarray:
        """(T, S, n_obstacles) surface distances for flat samples (T, 3), (T, 3), (T,)."""
        rot = flatness.flat_rotation(np.asarray(acc, float), np.asarray(yaw, float))
        centres = np.asarray(pos, float)[:, None, :] + np.einsum("tik,sk->tsi", rot, self.local)
        return scene.signed_distance(centres) - self.radii[:, None]


def obstacle_subset(scene: SceneGeometry, keep) -> SceneGeometry:
    """The obstacles of ``scene`` at column indices ``keep`` (boxes first, then planes)."""
    n_box = len(scene.boxes)
    return SceneGeometry(
        [scene.boxes[i] for i in keep if i < n_box],
        [scene.planes[i - n_box] for i in keep if i >= n_box],
    )


def sample_clearance(spheres: BodySpheres, scene: SceneGeometry, base, yaw, dt: float):
    """(times, per-sample minimum clearance, per-obstacle minimum) along a trajectory."""
    total = base.total_duration
    t = np.append(np.arange(0.0, total, dt), total)
    clr = spheres.clearance(scene, base.evaluate(t), base.evaluate(t, 2), yaw.evaluate(t)[:, 0])
    return t, clr.min(axis=(1, 2)), clr.min(axis=(0, 1))


def group_clearance(group, centres, radii) -> tuple[np.ndarray, np.ndarray]:
    """(per-sample minimum clearance (T,), per-obstacle minimum (O,)) of one envelope group
    at whole-body sphere centres (T, S, 3) with the spheres' ``radii`` (S,): only the
    group's own spheres are priced."""
    idx = list(group.spheres)
    d = group.scene.signed_distance(centres[:, idx]) - radii[idx, None]
    return d.min(axis=(1, 2)), d.min(axis=(0, 1))


class _Samples:
    """The whole-body sphere centres of a trajectory on a time grid, computed once and
    shared by every envelope group (each group then prices only its own spheres)."""

    def __init__(self, params: UAMParams, t, base, yaw, arm) -> None:
        self.t = t
        self.centres = sphere_centers(
            params, base.evaluate(t), base.evaluate(t, 2), yaw.evaluate(t)[:, 0], arm.evaluate(t)
        )
        self.radii = np.array([sp.radius for sp in params.collision_spheres])

    def clearance(self, group):
        """:func:`group_clearance` of ``group`` on this grid."""
        return group_clearance(group, self.centres, self.radii)


def with_envelope(
    report: FeasibilityReport, envelope, base, yaw, arm, cull: float = 0.5
) -> FeasibilityReport:
    """``report`` plus one ``clearance <group>`` check (>= its margin) per envelope group.

    Dense (the report's dt) against the group's obstacles within ``cull`` m of
    the coarse (0.1 s) samples, as :func:`with_clearance` does; a group with no
    obstacle that close passes on its coarse samples.
    """
    if envelope is None or not envelope.groups:
        return report
    total = base.total_duration
    coarse = _Samples(envelope.params, np.append(np.arange(0.0, total, 0.1), total), base, yaw, arm)
    dense = None
    checks = []
    for g in envelope.groups:
        at, (per_t, per_o) = coarse, coarse.clearance(g)
        near = np.flatnonzero(per_o < g.margin + cull)
        if near.size:
            if dense is None:
                t = np.append(np.arange(0.0, total, report.dt), total)
                dense = _Samples(envelope.params, t, base, yaw, arm)
            g = dataclasses.replace(g, scene=obstacle_subset(g.scene, near))
            at, (per_t, _) = dense, dense.clearance(g)
        k = int(np.argmin(per_t))
        checks.append(
            LimitCheck(
                f"clearance {g.name}",
                float(g.margin),
                float(per_t[k]),
                float(g.margin - per_t[k]),
                float(at.t[k]),
            )
        )
    return dataclasses.replace(report, checks=(*report.checks, *checks))


def with_clearance(
    report: FeasibilityReport,
    spheres: BodySpheres,
    scene: SceneGeometry | None,
    base,
    yaw,
    margin: float,
    cull: float = 0.5,
) -> FeasibilityReport:
    """``report`` plus the clearance check (>= margin): dense (the report's dt) against the
    obstacles within ``cull`` m of the coarse (0.1 s) samples, coarse against the rest.

    Between two coarse samples the body moves far less than ``cull`` under any sane
    speed limit, so an obstacle beyond it at every coarse sample cannot come closer
    than the margin in between.
    """
    if scene is None or not scene.n_obstacles:
        return report
    t, per_t, per_o = sample_clearance(spheres, scene, base, yaw, 0.1)
    near = np.flatnonzero(per_o < margin + cull)
    if near.size:
        scene = obstacle_subset(scene, near)
        t, per_t, per_o = sample_clearance(spheres, scene, base, yaw, report.dt)
    k = int(np.argmin(per_t))
    check = LimitCheck(
        "clearance", float(margin), float(per_t[k]), float(margin - per_t[k]), float(t[k])
    )
    return dataclasses.replace(
        report,
        checks=(*report.checks, check),
        min_clearance=float(per_t[k]),
        min_clearance_time=float(t[k]),
        min_clearance_obstacle=scene.names[int(np.argmin(per_o))],
    )
