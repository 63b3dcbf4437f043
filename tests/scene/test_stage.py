"""USD stage: determinism, round trip, atomic writes and clear errors on malformed stages."""

from __future__ import annotations

import dataclasses
import re

import pytest
from pxr import Gf, Usd, UsdGeom

from pipeline import constants as C
from pipeline.scene import schema as S
from pipeline.scene.compiler import compile_stage
from pipeline.scene.errors import SceneError
from pipeline.scene.layout import Pose
from pipeline.scene.randomiser import layout_for_seed
from pipeline.scene.stage import read_stage, write_stage


def _files(root):
    return {
        p.relative_to(root).as_posix(): p.read_bytes()
        for p in sorted(root.rglob("*"))
        if p.is_file()
    }


def test_same_seed_gives_identical_bytes_and_no_timestamps(tmp_path):
    a = write_stage(layout_for_seed("water_plant", 3), tmp_path / "a").parent
    b = write_stage(layout_for_seed("water_plant", 3), tmp_path / "b").parent
    fa, fb = _files(a), _files(b)
    assert fa == fb
    assert "scene.usda" in fa and sum(k.startswith("assets/") for k in fa) >= 3
    stamp = re.compile(rb"\d{4}-\d{2}-\d{2}|\d{2}:\d{2}:\d{2}|[Gg]enerated")
    for name, data in fa.items():
        assert not stamp.search(data), name
        assert str(tmp_path).encode() not in data, name  # only relative references


def test_different_seeds_give_different_stages(tmp_path):
    a = write_stage(layout_for_seed("grasp_bottle", 1), tmp_path / "a")
    b = write_stage(layout_for_seed("grasp_bottle", 2), tmp_path / "b")
    assert a.read_bytes() != b.read_bytes()


@pytest.mark.parametrize("task", C.SKILLS)
def test_round_trip_recovers_the_layout_exactly(skill_stages, task):
    layout, path = skill_stages[task]
    assert read_stage(path) == layout
    assert read_stage(path.parent) == layout  # a scene folder works too


def test_rewrite_replaces_the_folder_atomically(tmp_path):
    out = tmp_path / "scene"
    write_stage(layout_for_seed("grasp_bottle", 1), out)
    (out / "stale.txt").write_text("old")
    path = write_stage(layout_for_seed("store_block", 2), out)
    assert read_stage(path).task == "store_block"
    assert not (out / "stale.txt").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["scene"]  # no temp folders left


def test_invalid_layout_is_refused_before_anything_is_written(tmp_path):
    layout = layout_for_seed("grasp_bottle", 1)
    bad = dataclasses.replace(layout.assets[1], category="teapot")
    broken = dataclasses.replace(layout, assets=(layout.assets[0], bad, *layout.assets[2:]))
    with pytest.raises(SceneError, match=rf"{bad.instance_id}.*teapot"):
        write_stage(broken, tmp_path / "x")
    nan = dataclasses.replace(layout.assets[0], pose=Pose((float("nan"), 0.0, 1.0)))
    with pytest.raises(SceneError, match=rf"{nan.instance_id}.*finite"):
        write_stage(dataclasses.replace(layout, assets=(nan, *layout.assets[1:])), tmp_path / "x")
    assert list(tmp_path.iterdir()) == []


@pytest.fixture
def fresh(tmp_path):
    """A freshly written stage path and its layout (safe to mutate)."""
    layout = layout_for_seed("store_block", 4)
    return write_stage(layout, tmp_path / "scene"), layout


def _mutate(path, edit) -> None:
    stage = Usd.Stage.Open(str(path))
    edit(stage)
    stage.GetRootLayer().Save()


def _asset(stage, layout, i=0):
    return stage.GetPrimAtPath(f"{S.ASSETS}/{layout.assets[i].instance_id}")


def test_missing_world_is_reported(tmp_path):
    path = tmp_path / "scene.usda"
    stage = Usd.Stage.CreateNew(str(path))
    stage.SetDefaultPrim(UsdGeom.Xform.Define(stage, "/Scene").GetPrim())
    stage.GetRootLayer().Save()
    with pytest.raises(SceneError, match="missing prim /World"):
        read_stage(path)
    with pytest.raises(SceneError, match="no such stage file"):
        read_stage(tmp_path / "nope.usda")


@pytest.mark.parametrize(
    ("content", "message"),
    [
        (b"", r"is not a valid usda layer"),
        (b'#usda 1.0\n(\n  defaultPrim = "Wor', r"parse error at .*scene\.usda:3:\d+"),
        (bytes(range(256)) * 2, r"is not a valid usda layer"),
        (b"hello world\n", r"is not a valid usda layer"),
    ],
    ids=["empty", "truncated", "binary", "not-usd"],
)
def test_an_unreadable_stage_file_is_a_scene_error_naming_it(tmp_path, content, message):
    path = tmp_path / "scene.usda"
    path.write_bytes(content)
    with pytest.raises(SceneError, match=rf"scene\.usda: not a readable USD stage: .*{message}"):
        read_stage(path)


def test_missing_required_attributes_are_reported(fresh):
    path, _ = fresh
    _mutate(path, lambda s: s.GetPrimAtPath(S.WORLD).RemoveProperty("uam:task"))
    with pytest.raises(SceneError, match=r"/World: missing required attribute 'uam:task'"):
        read_stage(path)


def test_missing_asset_attribute_names_the_prim(fresh):
    path, layout = fresh
    _mutate(path, lambda s: _asset(s, layout, 1).RemoveProperty("uam:category"))
    prim = f"{S.ASSETS}/{layout.assets[1].instance_id}"
    with pytest.raises(SceneError, match=rf"{prim}: missing required attribute 'uam:category'"):
        read_stage(path)


def test_unknown_asset_category_names_the_prim(fresh):
    path, layout = fresh
    _mutate(path, lambda s: _asset(s, layout, 2).GetAttribute("uam:category").Set("teapot"))
    with pytest.raises(
        SceneError, match=rf"{layout.assets[2].instance_id}: unknown asset category 'teapot'"
    ):
        read_stage(path)


def _set_op(prim, op_name, value):
    prim.GetAttribute(op_name).Set(value)


def test_nan_transform_is_reported(fresh):
    path, layout = fresh
    nan = float("nan")
    _mutate(path, lambda s: _set_op(_asset(s, layout), "xformOp:translate", Gf.Vec3d(nan, 0, 1)))
    with pytest.raises(
        SceneError, match=rf"{layout.assets[0].instance_id}: transform is not finite"
    ):
        read_stage(path)


def test_scaled_asset_transform_is_non_rigid(fresh):
    path, layout = fresh
    _mutate(
        path, lambda s: UsdGeom.Xformable(_asset(s, layout)).AddScaleOp().Set(Gf.Vec3f(1.5, 1, 1))
    )
    with pytest.raises(SceneError, match=rf"{layout.assets[0].instance_id}: non-rigid transform"):
        read_stage(path)


def test_sheared_asset_transform_is_non_rigid(fresh):
    path, layout = fresh
    shear = Gf.Matrix4d(1, 0, 0, 0, 0.3, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1)

    def edit(stage):
        xf = UsdGeom.Xformable(_asset(stage, layout, 1))
        xf.AddTransformOp(opSuffix="shear").Set(shear)

    _mutate(path, edit)
    with pytest.raises(SceneError, match=rf"{layout.assets[1].instance_id}: non-rigid.*shear"):
        read_stage(path)


def test_scale_on_an_ancestor_makes_assets_non_rigid(fresh):
    path, _ = fresh
    _mutate(
        path,
        lambda s: UsdGeom.Xformable(s.GetPrimAtPath(S.ASSETS)).AddScaleOp().Set(Gf.Vec3f(2, 2, 2)),
    )
    with pytest.raises(SceneError, match=rf"{S.ASSETS}/\w+: non-rigid"):
        read_stage(path)


def test_extra_rigid_ops_are_refused(fresh):
    path, layout = fresh
    _mutate(path, lambda s: UsdGeom.Xformable(_asset(s, layout)).AddRotateZOp().Set(0.0))
    with pytest.raises(SceneError, match="xformOpOrder must be"):
        read_stage(path)


def test_wrong_up_axis_is_reported(fresh):
    path, _ = fresh
    _mutate(path, lambda s: UsdGeom.SetStageUpAxis(s, UsdGeom.Tokens.y))
    with pytest.raises(SceneError, match="upAxis must be Z"):
        read_stage(path)


def test_dangling_task_reference_is_reported(fresh):
    path, _ = fresh
    _mutate(path, lambda s: s.GetPrimAtPath(S.WORLD).GetAttribute("uam:targetId").Set("ghost"))
    with pytest.raises(SceneError, match="target_id: 'ghost'"):
        read_stage(path)


def test_a_deleted_asset_layer_is_named_when_the_stage_is_opened(fresh):
    """USD only warns about a reference it cannot open (the asset then has no meshes);
    reading or compiling the stage names the missing layer file."""
    path, layout = fresh
    iid = layout.assets[1].instance_id
    layer = path.parent / S.ASSET_DIR / f"{iid}.usda"
    layer.unlink()
    named = rf"Could not open asset @{re.escape(str(layer))}@ .*<{S.ASSETS}/{iid}>"
    with pytest.raises(SceneError, match=named):
        read_stage(path)
    with pytest.raises(SceneError, match=named):
        compile_stage(path)


def test_write_stage_never_replaces_what_is_not_a_scene(tmp_path):
    from pipeline.scene.errors import SceneError
    from pipeline.scene.randomiser import layout_for_seed
    from pipeline.scene.stage import write_stage

    layout = layout_for_seed("grasp_bottle", 0)
    a_file = tmp_path / "notes.txt"
    a_file.write_text("keep me")
    with pytest.raises(SceneError, match="not a folder"):
        write_stage(layout, a_file)
    assert a_file.read_text() == "keep me"
    other = tmp_path / "results"
    other.mkdir()
    (other / "table.csv").write_text("1,2")
    with pytest.raises(SceneError, match=r"without scene\.usda"):
        write_stage(layout, other)
    assert (other / "table.csv").read_text() == "1,2"
    path = write_stage(layout, tmp_path / "scene")
    assert write_stage(layout, tmp_path / "scene") == path  # an earlier scene is replaced
