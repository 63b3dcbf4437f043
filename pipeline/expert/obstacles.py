"""The scene and the robot as the whole-body planner sees them (pure numpy).

* Obstacles: every static prim of a :class:`SceneLayout` is an
  :class:`OrientedBox`; every resting asset is the box around its upright
  prism (footprint x height, from :mod:`pipeline.tasks.geometry`), which is
  conservative for cylinders and includes a plant's foliage.
* Robot spheres: the planner's collision spheres of ``UAMParams`` (base
  rotors, links, wrist) plus spheres on the wrist for the palm and the
  open fingers, plus, while an object is held, spheres along the held
  object's long axis (wrist x, :data:`pipeline.scene.reach.HELD_IN_WRIST`),
  so a held object counts as part of the robot and rolls with theta_3.
* :class:`CollisionGroup`: one obstacle set, the sphere subset checked
  against it and the clearance the optimiser keeps; a phase of the expert
  lists its groups (e.g. the target only against the base and links while
  the gripper closes on it), which become :class:`CollisionPenalty` terms
  and the dense clearance check.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, replace

import numpy as np

from pipeline.constants import GRAVITY
from pipeline.planning import jitswitch
from pipeline.planning.bounds import ClearanceBounds
from pipeline.planning.collision import (
    CollisionPenalty,
    flat_rotation_vjp,
    local_spheres,
    sphere_centers,
)
from pipeline.planning.penalties import DEFAULT_FN, SampledPenalty, SmoothL1, check_weight
from pipeline.planning.sdf import OrientedBox, SceneGeometry
from pipeline.robot import flatness
from pipeline.robot.kinematics import BODIES, sphere_joints
from pipeline.robot.params import CollisionSphere, UAMParams
from pipeline.scene.layout import AssetPlacement, SceneLayout
from pipeline.tasks import geometry as G

# palm (box +-0.06 along wrist y) and the open fingers (pads at y ~ +-0.05, tips 2 cm past the TCP)
GRIPPER_SPHERES = (
    ((0.0, 0.04, -0.02), 0.025),
    ((0.0, -0.04, -0.02), 0.025),
    ((0.0, 0.055, -0.06), 0.016),
    ((0.0, -0.055, -0.06), 0.016),
    ((0.0, 0.05, -0.092), 0.016),
    ((0.0, -0.05, -0.092), 0.016),
)
N_HELD = 5  # spheres along a held object


@dataclass(frozen=True)
class SphereSets:
    """Index sets into the planning params' collision spheres."""

    body: tuple[int, ...]  # the base and rotors
    arm: tuple[int, ...]  # links 1 and 2
    gripper: tuple[int, ...]  # wrist, palm, fingers
    held: tuple[int, ...]  # along the held object (empty when nothing is held)

    @property
    def robot(self) -> tuple[int, ...]:
        return self.body + self.arm + self.gripper

    @property
    def all(self) -> tuple[int, ...]:
        return self.robot + self.held


def held_object_spheres(params: UAMParams, asset: AssetPlacement) -> tuple[CollisionSphere, ...]:
    """Spheres on the wrist along a held asset's long axis (object z = wrist x)."""
    ext = G.extent(asset)
    r = float(max(ext.half[0], ext.half[1]))
    lo, hi = ext.bottom + r, max(ext.bottom + r, ext.top - r)
    return tuple(
        CollisionSphere("wrist", (float(z - ext.grasp_z), 0.0, -params.tcp_offset), r)
        for z in np.linspace(lo, hi, N_HELD)
    )


def planning_params(
    params: UAMParams, held: AssetPlacement | None = None
) -> tuple[UAMParams, SphereSets]:
    """``params`` with gripper (and held-object) spheres appended, and the index sets."""
    base = params.collision_spheres
    body = tuple(i for i, s in enumerate(base) if s.body == "base")
    arm = tuple(i for i, s in enumerate(base) if s.body in ("link1", "link2"))
    wrist = tuple(i for i, s in enumerate(base) if s.body == "wrist")
    grip = tuple(CollisionSphere("wrist", off, r) for off, r in GRIPPER_SPHERES)
    extra = held_object_spheres(params, held) if held is not None else ()
    spheres = (*base, *grip, *extra)
    n0, n1 = len(base), len(base) + len(grip)
    sets = SphereSets(body, arm, wrist + tuple(range(n0, n1)), tuple(range(n1, len(spheres))))
    return replace(params, collision_spheres=spheres), sets


ROUND = frozenset({"bottle", "cup", "ball", "plant_pot", "trash_bin"})  # circular footprints


def asset_box(asset: AssetPlacement, facing: float | None = None) -> OrientedBox:
    """The box around an upright asset's prism, rotated by its yaw.

    A round asset's box is turned to ``facing`` (the approach heading) when
    given, so its face towards the robot lies at the true radius.
    """
    ext = G.extent(asset)
    c = G.centre(asset) + np.array([0.0, 0.0, 0.5 * (ext.bottom + ext.top)])
    round_ = asset.category in ROUND and facing is not None
    yaw = float(facing) if round_ else G.yaw_of(asset.pose.quat)
    half = (ext.half[0], ext.half[1], 0.5 * (ext.top - ext.bottom))
    return OrientedBox.from_pose(
        c, (math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)), half, asset.instance_id
    )


def static_scene(layout: SceneLayout, exclude: Iterable[str] = ()) -> SceneGeometry:
    """Every static prim of the layout (less ``exclude``) as oriented boxes."""
    skip = set(exclude)
    return SceneGeometry(
        [
            OrientedBox.from_pose(s.pose.pos, s.pose.quat, s.half_size, s.name)
            for s in layout.static
            if s.name not in skip
        ]
    )


def asset_scene(
    layout: SceneLayout, ids: Iterable[str], facing: float | None = None
) -> SceneGeometry:
    """The named resting assets as boxes (round ones turned to ``facing``)."""
    return SceneGeometry([asset_box(layout.asset(i), facing) for i in ids])


@dataclass(frozen=True, eq=False)
class CollisionGroup:
    """Obstacles ``scene`` checked against robot spheres ``spheres`` keeping ``margin`` m."""

    name: str
    scene: SceneGeometry
    spheres: tuple[int, ...]
    margin: float

    def __post_init__(self) -> None:
        ClearanceBounds(self.margin)
        if not self.spheres:
            raise ValueError(f"collision group {self.name!r} checks no spheres")

    def penalty(self, params: UAMParams, weight: float) -> CollisionPenalty:
        """The sampled penalty of this group on trajectories base/yaw/arm."""
        return CollisionPenalty(
            self.scene, params, ClearanceBounds(self.margin), spheres=self.spheres, weight=weight
        )

    def clearance(self, params: UAMParams, pos, acc, yaw, theta) -> tuple[float, int, str]:
        """(smallest surface distance, sample index, obstacle name) over samples (T, ...)."""
        return self.clearance_at(params, sphere_centers(params, pos, acc, yaw, theta))

    def clearance_at(self, params: UAMParams, centres) -> tuple[float, int, str]:
        """:meth:`clearance` from the world centres (T, S, 3) of all of ``params``' spheres
        (one forward kinematics for every group of a phase)."""
        idx = list(self.spheres)
        radii = np.array([params.collision_spheres[i].radius for i in idx])
        d = self.scene.signed_distance(centres[:, idx]) - radii[:, None]
        flat = d.min(axis=1)  # (T, O)
        k, o = np.unravel_index(int(np.argmin(flat)), flat.shape)
        return float(flat[k, o]), int(k), self.scene.names[o]


def groups_of(
    specs: Sequence[tuple[str, SceneGeometry, tuple[int, ...], float]],
) -> tuple[CollisionGroup, ...]:
    """Collision groups from (name, scene, spheres, margin), skipping empty scenes/sets."""
    return tuple(CollisionGroup(n, sc, sp, m) for n, sc, sp, m in specs if sc.n_obstacles and sp)


def rest_slack(groups: Sequence[CollisionGroup], params: UAMParams, pos, yaw, theta):
    """(smallest clearance minus margin, group, obstacle) at a hover pose (>= 0: all kept)."""
    best = (math.inf, "", "")
    centres = sphere_centers(params, np.asarray(pos)[None], np.zeros((1, 3)), [yaw], [theta])
    for g in groups:
        c, _, obstacle = g.clearance_at(params, centres)
        if c - g.margin < best[0]:
            best = (c - g.margin, g.name, obstacle)
    return best


@dataclass(frozen=True, eq=False)
class GroupedCollisionPenalty(SampledPenalty):
    """All collision groups of a phase in one penalty: the kinematics run once per sample.

    The same cost and gradient as one :class:`CollisionPenalty` per group
    (``margin + radius - sdf`` priced by ``fn``, gradients through the flat
    attitude, yaw and joints), on trajectories ``base``, ``yaw``, ``arm``.
    """

    groups: tuple[CollisionGroup, ...]
    params: UAMParams
    weight: float = 1.0
    fn: SmoothL1 = DEFAULT_FN

    def __post_init__(self) -> None:
        check_weight(self)
        n_s = len(self.params.collision_spheres)
        radii = np.array([s.radius for s in self.params.collision_spheres])
        parts = []
        for g in self.groups:
            idx = np.array(g.spheres, dtype=int)
            if idx.min() < 0 or idx.max() >= n_s or len(set(g.spheres)) != idx.size:
                raise ValueError(f"group {g.name!r}: spheres must be distinct indices < {n_s}")
            parts.append((g.scene, idx, np.ascontiguousarray(radii[idx][:, None] + g.margin)))
        object.__setattr__(self, "_parts", tuple(parts))
        p = self.params
        arm = (np.array(p.shoulder_pos, float), np.array([p.l1, p.l2, GRAVITY]))
        spheres = (
            np.array([BODIES.index(s.body) for s in p.collision_spheres], dtype=np.int64),
            np.array([s.offset for s in p.collision_spheres], dtype=float).reshape(-1, 3),
            sphere_joints(p).astype(np.int64),
        )
        object.__setattr__(self, "_kernel_args", (arm, spheres, *self._tables()))

    def orders(self) -> dict[str, int]:
        return {"base": 2, "yaw": 0, "arm": 0}

    def _centres(self, samples):
        base = samples["base"]
        pos, acc, yaw = base[0], base[2], samples["yaw"][0][..., 0]
        rot = flatness.flat_rotation(acc, yaw)
        local, jac = local_spheres(self.params, samples["arm"][0])
        centres = pos[..., None, :] + np.einsum("...ik,...sk->...si", rot, local)
        return acc, yaw, rot, local, jac, centres

    def violation(self, samples) -> float:
        centres = self._centres(samples)[-1]
        return max(
            float(np.max(th - sc.signed_distance(centres[..., idx, :])))
            for sc, idx, th in self._parts
        )

    def _tables(self) -> tuple:
        """The groups as the flat arrays of :func:`._clearance_jit.grouped_penalty`."""
        sph, thr, sptr, bptr, lptr, boxes, planes = [], [], [0], [0], [0], [], []
        for sc, idx, th in self._parts:
            sph.extend(idx.tolist())
            thr.extend(th[:, 0].tolist())
            c, r, h, n, o = sc.kernel_arrays()
            boxes.append((c, r, h))
            planes.append((n, o))
            sptr.append(len(sph))
            bptr.append(bptr[-1] + len(c))
            lptr.append(lptr[-1] + len(o))
        ints = lambda v: np.array(v, dtype=np.int64)  # noqa: E731
        tables = (ints(sph), np.array(thr, float), ints(sptr), ints(bptr), ints(lptr))
        cat = lambda parts, k, shape: np.ascontiguousarray(  # noqa: E731
            np.concatenate([p[k] for p in parts]).reshape(shape), dtype=float
        )
        box_arrays = (cat(boxes, 0, (-1, 3)), cat(boxes, 1, (-1, 3, 3)), cat(boxes, 2, (-1, 3)))
        return tables, box_arrays, (cat(planes, 0, (-1, 3)), cat(planes, 1, (-1,)))

    def _compiled(self, kernel, code, samples):
        """:meth:`evaluate` in one kernel call (:mod:`pipeline.planning._clearance_jit`)."""
        base = samples["base"]
        shape = base[0].shape[:-1]
        flat = tuple(
            np.ascontiguousarray(a.reshape(-1, 3) if a.shape[-1:] == (3,) else a.reshape(-1))
            for a in (base[0], base[2], samples["yaw"][0][..., 0], samples["arm"][0])
        )
        n = flat[0].shape[0]
        out = (np.empty(n), np.empty((n, 3)), np.empty((n, 3)), np.empty(n), np.empty((n, 3)))
        status = kernel.grouped_penalty(flat, *self._kernel_args, *code, out)
        if status != kernel.ST_OK:
            raise ValueError("acceleration is free fall (|acc + g e_z| ~ 0): attitude undefined")
        cost, g_p, g_acc, g_yaw, g_th = out
        return cost.reshape(shape), {
            "base": {0: g_p.reshape(*shape, 3), 2: g_acc.reshape(*shape, 3)},
            "yaw": {0: g_yaw.reshape(*shape, 1)},
            "arm": {0: g_th.reshape(*shape, 3)},
        }

    def evaluate(self, samples):
        kernel = jitswitch.clearance()
        code = None if kernel is None else kernel.fn_code(self.fn)
        if code is not None:
            return self._compiled(kernel, code, samples)
        acc, yaw, rot, local, jac, centres = self._centres(samples)  # the numpy reference
        g_c = np.zeros_like(centres)
        total = np.zeros(centres.shape[:-2])
        for sc, idx, th in self._parts:
            dist, grad = sc.signed_distance_and_grad(centres[..., idx, :])
            f, df = self.fn(th - dist)
            g_c[..., idx, :] -= np.einsum("...so,...soi->...si", df, grad)
            total = total + f.sum((-1, -2))
        g_acc, g_yaw = flat_rotation_vjp(acc, yaw, np.einsum("...si,...sk->...ik", g_c, local))
        g_world = np.einsum("...si,...ik->...sk", g_c, rot)
        return total, {
            "base": {0: g_c.sum(-2), 2: g_acc},
            "yaw": {0: g_yaw[..., None]},
            "arm": {0: np.einsum("...sk,...skj->...j", g_world, jac)},
        }
