"""Write a :class:`SceneLayout` as a USD stage (the source of truth) and read it back.

``write_stage`` writes ``scene.usda`` plus one asset layer per instance into a
temporary sibling folder and renames it into place, so a reader never sees a
half-written scene.  The output is a pure function of the layout (no
timestamps, no absolute paths): the same seed gives the same bytes.
``read_stage`` validates as it reads and raises :class:`SceneError` naming the
prim path at fault.
"""

from __future__ import annotations

import os
import re
import shutil
import tempfile
from pathlib import Path

import numpy as np
from pxr import Gf, Sdf, Tf, Usd, UsdGeom, UsdPhysics, Vt

from pipeline import constants as C
from pipeline.scene import schema as S
from pipeline.scene.asset_layer import write_asset_layer
from pipeline.scene.assets import build_asset, check_category
from pipeline.scene.errors import SceneError
from pipeline.scene.layout import AssetPlacement, Pose, SceneLayout, StaticPrim, UAMInitialState
from pipeline.scene.usd_util import add_pose_ops, decompose, op_order, quat_tuple
from pipeline.scene.validate import validate_layout

RIGID_OPS = ("xformOp:translate", "xformOp:orient")
STATIC_OPS = (*RIGID_OPS, "xformOp:scale")


def write_stage(layout: SceneLayout, out_dir: str | os.PathLike) -> Path:
    """Write ``layout`` to ``out_dir`` (replacing it) and return the stage path.

    Masses are stored in ``physics:mass``, a float32 attribute of
    UsdPhysics.MassAPI; the randomiser rounds masses to float32 so its layouts
    round-trip exactly.  Raises :class:`SceneError` for an invalid layout
    before anything is written.
    """
    validate_layout(layout)
    out = Path(out_dir)
    _check_replaceable(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.tmp-", dir=out.parent))
    try:
        _author(layout, tmp)
        if out.exists():
            old = tmp.with_name(tmp.name + "-old")
            os.replace(out, old)
            os.replace(tmp, out)
            shutil.rmtree(old)
        else:
            os.replace(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return out / S.STAGE_FILE


def _check_replaceable(out: Path) -> None:
    """Refuse to replace anything but an empty folder or an earlier scene folder."""
    if not out.exists():
        return
    if not out.is_dir():
        raise SceneError(f"write_stage: {out} exists and is not a folder; not replacing it")
    if any(out.iterdir()) and not (out / S.STAGE_FILE).is_file():
        raise SceneError(
            f"write_stage: {out} is a non-empty folder without {S.STAGE_FILE}; "
            "not replacing something that is not a scene"
        )


def _author(layout: SceneLayout, root: Path) -> None:
    (root / S.ASSET_DIR).mkdir()
    for a in layout.assets:
        geom = build_asset(a.category, a.dims, f"asset {a.instance_id!r}")
        write_asset_layer(geom, C.COLORS[a.color], root / S.ASSET_DIR / f"{a.instance_id}.usda")
    stage = Usd.Stage.CreateNew(str(root / S.STAGE_FILE))
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.z)
    UsdGeom.SetStageMetersPerUnit(stage, 1.0)
    UsdPhysics.SetStageKilogramsPerUnit(stage, 1.0)
    world = UsdGeom.Xform.Define(stage, S.WORLD).GetPrim()
    stage.SetDefaultPrim(world)
    S.set_attrs(world, S.WORLD_ATTRS, _world_values(layout))
    scene = UsdPhysics.Scene.Define(stage, f"{S.WORLD}/PhysicsScene")
    scene.CreateGravityDirectionAttr(Gf.Vec3f(0.0, 0.0, -1.0))
    scene.CreateGravityMagnitudeAttr(C.GRAVITY)
    _author_uam(stage, layout.uam)
    UsdGeom.Xform.Define(stage, S.ENVIRONMENT)
    for s in layout.static:
        _author_static(stage, s)
    UsdGeom.Xform.Define(stage, S.ASSETS)
    for a in layout.assets:
        _author_asset(stage, a)
    stage.GetRootLayer().Save()


def _world_values(layout: SceneLayout) -> dict:
    return {
        "uam:schemaVersion": S.SCHEMA_VERSION,
        "uam:task": layout.task,
        "uam:seed": int(layout.seed),
        "uam:targetId": layout.target_id,
        "uam:receptacleId": layout.receptacle_id or "",
        "uam:heldId": layout.held_id or "",
    }


def _author_uam(stage: Usd.Stage, u: UAMInitialState) -> None:
    prim = UsdGeom.Xform.Define(stage, S.UAM).GetPrim()
    values = {
        "uam:initial:pos": Gf.Vec3d(*u.pos),
        "uam:initial:yaw": float(u.yaw),
        "uam:initial:theta": Gf.Vec3d(*u.theta),
        "uam:initial:gripClosed": bool(u.grip_closed),
    }
    S.set_attrs(prim, S.UAM_ATTRS, values)


def _author_static(stage: Usd.Stage, s: StaticPrim) -> None:
    cube = UsdGeom.Cube.Define(stage, f"{S.ENVIRONMENT}/{s.name}")
    cube.CreateSizeAttr(2.0)
    add_pose_ops(cube, s.pose.pos, s.pose.quat, scale=s.half_size)
    cube.CreateDisplayColorAttr(Vt.Vec3fArray([Gf.Vec3f(*C.COLORS[s.color][:3])]))
    UsdPhysics.CollisionAPI.Apply(cube.GetPrim())
    S.set_attrs(
        cube.GetPrim(),
        S.STATIC_ATTRS,
        {"uam:kind": s.kind, "uam:area": s.area, "uam:color": s.color},
    )


def _author_asset(stage: Usd.Stage, a: AssetPlacement) -> None:
    xf = UsdGeom.Xform.Define(stage, f"{S.ASSETS}/{a.instance_id}")
    prim = xf.GetPrim()
    prim.GetReferences().AddReference(f"./{S.ASSET_DIR}/{a.instance_id}.usda")
    add_pose_ops(xf, a.pose.pos, a.pose.quat)
    UsdPhysics.RigidBodyAPI.Apply(prim)
    UsdPhysics.MassAPI.Apply(prim).CreateMassAttr(float(a.mass))
    values = {
        "uam:category": a.category,
        "uam:instanceId": a.instance_id,
        "uam:color": a.color,
        "uam:area": a.area,
        "uam:support": a.support,
    }
    S.set_attrs(prim, S.ASSET_ATTRS, values)
    for key, value in a.dims.items():
        prim.CreateAttribute(S.DIMS_PREFIX + key, Sdf.ValueTypeNames.Double, custom=True).Set(
            float(value)
        )


def usd_error(exc: Exception) -> str:
    """The first message of a ``pxr.Tf.ErrorException``, without USD's C++ source location."""
    parse = re.search(r"([^\s']+:\d+:\d+): parse error", str(exc))
    if parse:  # the parser's message spells out its whole grammar rule: keep the place
        return f"parse error at {parse.group(1)}"
    found = re.findall(r"in file [^\n]*? : '(.*?)'\s*$", str(exc), flags=re.MULTILINE)
    return (found[0] if found else str(exc).strip().splitlines()[0])[:300]


def open_stage(path_or_stage) -> Usd.Stage:
    """A ``Usd.Stage`` from a stage, a ``.usda`` path or a scene folder (freshly reloaded)."""
    if isinstance(path_or_stage, Usd.Stage):
        return path_or_stage
    path = Path(path_or_stage)
    if path.is_dir():
        path = path / S.STAGE_FILE
    if not path.is_file():
        raise SceneError(f"{path}: no such stage file")
    was_open = Sdf.Layer.Find(str(path)) is not None
    try:
        stage = Usd.Stage.Open(str(path))
    except Tf.ErrorException as exc:  # empty, truncated, binary or not USD at all
        raise SceneError(f"{path}: not a readable USD stage: {usd_error(exc)}") from None
    if stage is None:
        raise SceneError(f"{path}: USD could not open the stage")
    if was_open:
        stage.Reload()  # another handle may hold stale layers of this path
    missing = stage.GetCompositionErrors()  # e.g. a deleted asset layer: USD only warns
    if missing:
        raise SceneError(
            f"{path}: {missing[0]}"
            + (f" (and {len(missing) - 1} more composition errors)" if len(missing) > 1 else "")
        )
    return stage


def read_stage(path_or_stage) -> SceneLayout:
    """The :class:`SceneLayout` stored in a stage, validated (:class:`SceneError` on faults)."""
    stage = open_stage(path_or_stage)
    world = S.require_prim(stage, S.WORLD)
    _check_stage_metadata(stage, world)
    w = S.get_attrs(world, S.WORLD_ATTRS)
    if w["uam:schemaVersion"] != S.SCHEMA_VERSION:
        raise SceneError(
            f"{S.WORLD}: uam:schemaVersion {w['uam:schemaVersion']} != {S.SCHEMA_VERSION}"
        )
    cache = UsdGeom.XformCache()
    static = tuple(
        _read_static(p, cache) for p in S.require_prim(stage, S.ENVIRONMENT).GetChildren()
    )
    assets = tuple(_read_asset(p, cache) for p in S.require_prim(stage, S.ASSETS).GetChildren())
    layout = SceneLayout(
        seed=int(w["uam:seed"]),
        task=str(w["uam:task"]),
        static=static,
        assets=assets,
        uam=_read_uam(S.require_prim(stage, S.UAM)),
        target_id=str(w["uam:targetId"]),
        receptacle_id=str(w["uam:receptacleId"]) or None,
        held_id=str(w["uam:heldId"]) or None,
    )
    validate_layout(layout)
    return layout


def _check_stage_metadata(stage: Usd.Stage, world: Usd.Prim) -> None:
    where = stage.GetRootLayer().identifier
    if stage.GetDefaultPrim() != world:
        raise SceneError(f"{where}: defaultPrim must be {S.WORLD}")
    if UsdGeom.GetStageUpAxis(stage) != UsdGeom.Tokens.z:
        raise SceneError(f"{where}: upAxis must be Z, got {UsdGeom.GetStageUpAxis(stage)}")
    if UsdGeom.GetStageMetersPerUnit(stage) != 1.0:
        raise SceneError(
            f"{where}: metersPerUnit must be 1, got {UsdGeom.GetStageMetersPerUnit(stage)}"
        )


def _read_uam(prim: Usd.Prim) -> UAMInitialState:
    v = S.get_attrs(prim, S.UAM_ATTRS)
    return UAMInitialState(
        pos=S.finite_tuple(prim, "uam:initial:pos", v["uam:initial:pos"]),
        yaw=S.finite_tuple(prim, "uam:initial:yaw", [v["uam:initial:yaw"]])[0],
        theta=S.finite_tuple(prim, "uam:initial:theta", v["uam:initial:theta"]),
        grip_closed=bool(v["uam:initial:gripClosed"]),
    )


def _pose_from_ops(prim: Usd.Prim, cache: UsdGeom.XformCache, expected_ops, allow_scale: bool):
    """(pose, scale) from the op values; checks op order, finiteness and rigid ancestors."""
    xf = UsdGeom.Xformable(prim)
    ops = {op.GetOpName(): op.Get() for op in xf.GetOrderedXformOps()}
    pos_w, quat_w, scale = decompose(prim, cache.GetLocalToWorldTransform(prim), allow_scale)
    if op_order(prim) != expected_ops:
        raise SceneError(
            f"{prim.GetPath()}: xformOpOrder must be {list(expected_ops)}, "
            f"got {list(op_order(prim))}"
        )
    pos = S.finite_tuple(prim, "xformOp:translate", ops["xformOp:translate"])
    quat = S.finite_tuple(prim, "xformOp:orient", quat_tuple(ops["xformOp:orient"]))
    if not np.allclose(pos, pos_w, atol=1e-9) or abs(abs(np.dot(quat, quat_w)) - 1.0) > 1e-9:
        raise SceneError(f"{prim.GetPath()}: an ancestor prim has a non-identity transform")
    if "xformOp:scale" in ops:
        scale = S.finite_tuple(prim, "xformOp:scale", ops["xformOp:scale"])
    return Pose(pos, quat), scale


def _read_static(prim: Usd.Prim, cache: UsdGeom.XformCache) -> StaticPrim:
    if not prim.IsA(UsdGeom.Cube):
        raise SceneError(
            f"{prim.GetPath()}: static prims must be UsdGeom.Cube, got {prim.GetTypeName()!r}"
        )
    v = S.get_attrs(prim, S.STATIC_ATTRS)
    pose, scale = _pose_from_ops(prim, cache, STATIC_OPS, allow_scale=True)
    size = float(UsdGeom.Cube(prim).GetSizeAttr().Get())
    half = S.finite_tuple(prim, "half size", [0.5 * size * s for s in scale])
    return StaticPrim(prim.GetName(), v["uam:kind"], v["uam:area"], pose, half, v["uam:color"])


def _read_asset(prim: Usd.Prim, cache: UsdGeom.XformCache) -> AssetPlacement:
    v = S.get_attrs(prim, S.ASSET_ATTRS)
    check_category(v["uam:category"], str(prim.GetPath()))
    if v["uam:instanceId"] != prim.GetName():
        raise SceneError(f"{prim.GetPath()}: uam:instanceId {v['uam:instanceId']!r} != prim name")
    if not prim.HasAPI(UsdPhysics.RigidBodyAPI) or not prim.HasAPI(UsdPhysics.MassAPI):
        raise SceneError(f"{prim.GetPath()}: assets need UsdPhysics RigidBodyAPI and MassAPI")
    pose, _ = _pose_from_ops(prim, cache, RIGID_OPS, allow_scale=False)
    mass = S.get_attr(prim, "physics:mass")
    dims = {
        a.GetName()[len(S.DIMS_PREFIX) :]: float(a.Get())
        for a in prim.GetAttributes()
        if a.GetName().startswith(S.DIMS_PREFIX)
    }
    return AssetPlacement(
        instance_id=prim.GetName(),
        category=v["uam:category"],
        color=v["uam:color"],
        area=v["uam:area"],
        pose=pose,
        support=v["uam:support"],
        dims=dims,
        mass=float(mass),
    )
