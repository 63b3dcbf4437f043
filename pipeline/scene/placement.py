"""Identities and poses of the movable assets on their supports.

Objects stand upright with a random yaw, resting exactly on the support's
top surface (``z = top - bottom_z``).  The interaction object (the grasp
target, or the receptacle when the target is held) is placed in a band near
the table's approach edge so the UAM can reach it; the rest anywhere on the
table top.  The trash bin stands on the floor beside the table.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from pipeline.scene.asset_types import AssetGeometry
from pipeline.scene.assets import build_asset, sample_dims
from pipeline.scene.geometry import (
    Footprint,
    footprint_inside_rect,
    footprints_overlap,
    quat_yaw,
    rect_distance,
    to_world_2d,
    yaw_quat,
)
from pipeline.scene.layout import AssetPlacement, Pose, StaticPrim
from pipeline.scene.ranges import LayoutRanges, uniform
from pipeline.scene.requests import SceneRequest

OBJECT_COLORS = ("red", "green", "blue", "yellow", "orange", "purple", "white", "black")
TRIES_PER_OBJECT = 40


@dataclass(frozen=True)
class Identity:
    role: str  # "target", "receptacle" or "distractor"
    category: str
    color: str


def sample_identities(rng: np.random.Generator, request: SceneRequest) -> list[Identity]:
    """Target, receptacle and distractors; (category, colour) of target/receptacle is unique."""
    out = [Identity("target", request.target, str(rng.choice(OBJECT_COLORS)))]
    if request.receptacle is not None:
        out.append(Identity("receptacle", request.receptacle, str(rng.choice(OBJECT_COLORS))))
    taken = {(i.category, i.color) for i in out}
    n = int(rng.integers(request.n_distractors[0], request.n_distractors[1] + 1))
    for k in range(n):
        same = (
            k == 0
            and request.same_category_distractor
            and request.target in request.distractor_categories
        )
        category = request.target if same else str(rng.choice(request.distractor_categories))
        colors = [c for c in OBJECT_COLORS if (category, c) not in taken]
        out.append(Identity("distractor", category, str(rng.choice(colors))))
    return out


def f32(x: float) -> float:
    """``x`` rounded to float32 (USD stores masses as float), so the layout round-trips."""
    return float(np.float32(x))


def footprint(asset: AssetPlacement, geometry: AssetGeometry) -> Footprint:
    """The 2-D footprint of an upright asset in the world."""
    return Footprint(
        asset.pose.pos[:2],
        quat_yaw(asset.pose.quat),
        geometry.footprint_half,
        geometry.footprint_circle,
    )


def support_top(prim: StaticPrim) -> float:
    return prim.pose.pos[2] + prim.half_size[2]


def make_asset(
    iid: str, ident: Identity, geometry: AssetGeometry, area, pos_xy, z, yaw, support
) -> AssetPlacement:
    pose = Pose((float(pos_xy[0]), float(pos_xy[1]), float(z - geometry.bottom_z)), yaw_quat(yaw))
    return AssetPlacement(
        iid,
        ident.category,
        ident.color,
        area,
        pose,
        support,
        dict(geometry.dims),
        f32(geometry.mass),
    )


def _standing_at(rng, iid, ident, geometry, area, xy, support: StaticPrim, r: LayoutRanges):
    """The asset at world ``xy`` of ``area``, standing on ``support``, its yaw drawn from ``r``."""
    yaw = uniform(rng, r.object_yaw)
    return make_asset(iid, ident, geometry, area, xy, support_top(support), yaw, support.name)


def place_on_table(rng, iid, ident, table: StaticPrim, others, r: LayoutRanges, front: bool):
    """An upright asset on ``table`` clear of ``others`` ((asset, footprint) pairs), or None."""
    geometry = build_asset(ident.category, sample_dims(ident.category, rng))
    hx, hy = table.half_size[:2]
    tyaw = quat_yaw(table.pose.quat)
    rb = (
        math.hypot(*geometry.footprint_half)
        if not geometry.footprint_circle
        else geometry.footprint_half[0]
    )
    lim = (hx - r.edge_margin - rb, hy - r.edge_margin - rb)
    for _ in range(TRIES_PER_OBJECT):
        lx = rng.uniform(-max(lim[0], 0.0), max(lim[0], 0.0))
        ly = (
            hy - uniform(rng, r.target_depth)
            if front
            else rng.uniform(-max(lim[1], 0.0), max(lim[1], 0.0))
        )
        xy = to_world_2d((lx, ly), table.pose.pos[:2], tyaw)
        asset = _standing_at(rng, iid, ident, geometry, table.area, xy, table, r)
        fp = footprint(asset, geometry)
        if not footprint_inside_rect(fp, table.pose.pos[:2], tyaw, (hx, hy), r.edge_margin):
            continue
        if any(footprints_overlap(fp, other, r.object_margin) for _, other in others):
            continue
        return asset, geometry
    return None


def place_beside_table(
    rng, iid, ident, table: StaticPrim, floor: StaticPrim, static, r: LayoutRanges
):
    """An upright asset on the floor at one end of ``table``, near its approach side, or None."""
    geometry = build_asset(ident.category, sample_dims(ident.category, rng))
    rad = max(geometry.footprint_half)
    hx, hy = table.half_size[:2]
    tyaw = quat_yaw(table.pose.quat)
    for side in rng.permutation([-1.0, 1.0]):
        lx = side * (hx + uniform(rng, r.bin_gap) + rad)
        ly = hy - rad - rng.uniform(0.0, 0.15)
        xy = to_world_2d((lx, ly), table.pose.pos[:2], tyaw)
        asset = _standing_at(rng, iid, ident, geometry, table.area, xy, floor, r)
        tall = [s for s in static if s.kind != "floor"]
        if all(
            rect_distance(xy, s.pose.pos[:2], quat_yaw(s.pose.quat), s.half_size[:2])
            >= rad + r.edge_margin
            for s in tall
        ):
            return asset, geometry
    return None
