"""Object estimates from the robot's own views against the simulator's true poses.

The truth of an instance is the world box of its visual meshes' vertices in the state
observed (:func:`pipeline.perception.truth.true_box`: what the cameras render).
Tolerances come from measurements at 160 x 120 with the default noise (seeds 100-103
and 200-203 of every skill, the UAM at its initial state): from views that show an
instance whole, a median error of 0.7 cm and at most 3.0 cm; from partial views, up to
0.66 of the radius of the instance's circumscribed sphere (a trash bin behind the held
bottle: 9 cm).  On this module's seeds (300, 301): 21 instances seen whole, median
0.67 cm, at most 2.7 cm; 35 estimated in all, at most 0.31 of their radius.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from pipeline import constants as C
from pipeline.mj import mujoco
from pipeline.perception.camera import project
from pipeline.perception.observe import (
    DepthNoise,
    DepthSegRenderer,
    instance_of_geom,
    known_size,
    observe,
)
from pipeline.perception.truth import true_box
from pipeline.scene.layout import AssetPlacement, Pose
from tests.perception.scenes import H, Scene, W

SEEDS = (300, 301)  # fresh seeds of every skill
TOL_COMPLETE = 0.04  # m, any instance some camera sees whole (measured <= 3.0 cm)
TOL_PARTIAL = 1.0  # of the instance's circumscribed radius, seen only in part (measured 0.66)
TOL_MOVED = 0.015  # m, an estimate's displacement against the object's


@pytest.fixture(scope="module")
def scenes(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("perception")
    built = {(skill, seed): Scene(skill, seed, tmp) for skill in C.SKILLS for seed in SEEDS}
    yield built
    for scene in built.values():
        scene.renderer.close()


def test_estimates_from_whole_views_are_within_tolerance_of_the_true_boxes(scenes):
    errors = {}
    for (skill, seed), scene in scenes.items():
        for iid, est in scene.observe(seed, partial=False).items():
            errors[f"{skill}/{seed}/{iid}"] = scene.error(est)[0]
    values = np.array(list(errors.values()))
    summary = f"median {np.median(values) * 100:.2f} cm over {len(values)} instances"
    assert len(values) >= len(scenes), summary
    worst = {k: round(v * 100, 2) for k, v in errors.items() if v > TOL_COMPLETE}
    assert not worst, f"errors (cm) above {TOL_COMPLETE * 100} cm: {worst}; {summary}"


def test_estimates_from_partial_views_stay_on_the_object(scenes):
    ratios, errors, n_extra = {}, [], 0
    for (skill, seed), scene in scenes.items():
        whole, every = scene.observe(seed, partial=False), scene.observe(seed)
        assert set(whole) <= set(every)
        n_extra += len(set(every) - set(whole))
        for iid, est in every.items():
            err, radius = scene.error(est)
            ratios[f"{skill}/{seed}/{iid}"] = err / radius
            errors.append(err)
    summary = f"median {np.median(errors) * 100:.2f} cm over {len(errors)} instances"
    assert n_extra > 0, summary  # some are seen only in part (occluded, or cut by the frame)
    worst = {k: round(v, 2) for k, v in ratios.items() if v > TOL_PARTIAL}
    assert not worst, f"error / circumscribed radius above {TOL_PARTIAL}: {worst}; {summary}"


def test_the_estimates_carry_the_layouts_category_cameras_and_time(scenes):
    scene = scenes[("grasp_bottle", SEEDS[0])]
    scene.data.time = 4.5
    try:
        ests = scene.observe()
    finally:
        scene.data.time = 0.0
    assert ests
    for iid, est in ests.items():
        assert est.category == scene.layout.asset(iid).category and est.t == 4.5
        assert set(est.cameras) <= set(C.CAMERAS) and est.n_points >= 1


def test_an_object_moved_by_hand_moves_its_estimate_by_as_much(fresh):
    before = fresh.observe(1, partial=False)
    assert before, "no instance seen whole in the fresh scene"
    iid = fresh.layout.target_id if fresh.layout.target_id in before else next(iter(before))
    asset = fresh.layout.asset(iid)
    shift = np.array([0.05, -0.04, 0.0])
    fresh.move(iid, np.asarray(asset.pose.pos) + shift, asset.pose.quat)
    after = fresh.observe(2, partial=False)
    assert iid in after, f"{iid} not seen whole after the move"
    moved = np.asarray(after[iid].centre) - np.asarray(before[iid].centre)
    assert np.linalg.norm(moved - shift) < TOL_MOVED, f"{iid} moved {moved}, by hand {shift}"


def _in_frustum(scene: Scene, point) -> bool:
    views = scene.renderer.views(scene.data)
    view = views[C.CAMERA_BASE]
    uv, depth = project(np.asarray(point, dtype=float)[None], view.intr, view.pos, view.R)
    (u, v), d = uv[0], depth[0]
    return bool(d > 0 and 0 <= u < W and 0 <= v < H)


def test_an_object_behind_the_partition_is_not_estimated(roomy):
    """The UAM faces the partition from 2 m; an object on the floor 1 m behind it is inside
    the base camera's frustum but hidden; 0.7 m in front of it, it is seen."""
    wall = roomy.layout.static_prim("partition_south")
    x_wall, y = wall.pose.pos[0], wall.pose.pos[1]
    roomy.place_uam((x_wall - 2.0, y, 1.3), yaw=0.0)
    asset = max(roomy.layout.assets, key=lambda a: float(np.prod(known_size(a))))
    iid = asset.instance_id
    z = known_size(asset)[2] / 2 + 0.001
    behind = (x_wall + 1.0, y, z)
    roomy.move(iid, behind, asset.pose.quat)
    assert _in_frustum(roomy, true_box(roomy.model, roomy.data, roomy.compiled.body_ids[iid])[0])
    assert iid not in roomy.observe(3)
    roomy.move(iid, (x_wall - 0.7, y, z), asset.pose.quat)  # the control: in front of it
    seen = roomy.observe(3)
    assert iid in seen and roomy.error(seen[iid])[0] < TOL_COMPLETE


def test_an_object_out_of_both_views_is_not_estimated(fresh):
    iid = fresh.layout.target_id
    assert iid in fresh.observe(4)
    base = fresh.data.xpos[fresh.model.body(C.BASE_BODY).id]
    fresh.move(iid, base + np.array([0.0, 0.0, 0.6]))  # above the robot: no camera looks up
    assert iid not in fresh.observe(4)
    assert fresh.observe(4), "the other objects are still seen"


def test_the_same_seed_gives_the_same_estimates_and_another_seed_others(scenes):
    scene = scenes[("store_block", SEEDS[0])]
    a = [e.to_json() for e in scene.observe(7).values()]
    b = [e.to_json() for e in scene.observe(7).values()]
    c = [e.to_json() for e in scene.observe(8).values()]
    assert a and a == b
    assert a != c and [e["instance"] for e in a] == [e["instance"] for e in c]


def test_noise_free_estimates_do_not_depend_on_the_seed(scenes):
    scene = scenes[("grasp_bottle", SEEDS[1])]
    quiet = DepthNoise(sigma=0.0, sigma_per_m2=0.0, dropout=0.0)
    runs = [
        observe(scene.renderer, scene.data, scene.layout, 0.0, quiet, np.random.default_rng(s))
        for s in (0, 1)
    ]
    assert runs[0] and runs[0] == runs[1]


def test_the_noise_grows_with_depth_squared_and_drops_pixels():
    noise = DepthNoise(sigma=0.002, sigma_per_m2=0.004, dropout=0.1)
    depth = np.concatenate([np.full((200, 200), 0.5), np.full((200, 200), 3.0)])
    noisy = noise.apply(depth, np.random.default_rng(0))
    dropped = np.isnan(noisy)
    assert abs(dropped.mean() - 0.1) < 0.005
    for rows, d in ((slice(0, 200), 0.5), (slice(200, 400), 3.0)):
        err, sigma = (noisy[rows] - d)[~dropped[rows]], 0.002 + 0.004 * d**2
        assert abs(err.mean()) < 5 * sigma / math.sqrt(err.size)
        assert err.std() == pytest.approx(sigma, rel=0.03)
    again = noise.apply(depth, np.random.default_rng(0))
    np.testing.assert_array_equal(noisy, again)


@pytest.mark.parametrize(
    ("kw", "match"),
    [
        ({"sigma": -0.001}, "DepthNoise: sigma must be finite and >= 0, got -0.001"),
        ({"sigma_per_m2": float("nan")}, "DepthNoise: sigma_per_m2 must be finite and >= 0"),
        ({"dropout": 1.0}, r"DepthNoise: dropout must be in \[0, 1\), got 1.0"),
        ({"dropout": -0.1}, r"DepthNoise: dropout must be in \[0, 1\), got -0.1"),
    ],
)
def test_noise_parameters_are_validated(kw, match):
    with pytest.raises(ValueError, match=match):
        DepthNoise(**kw)


def test_views_are_rendered_from_qpos_without_touching_the_simulation(scenes):
    scene = scenes[("water_plant", SEEDS[0])]
    work = mujoco.MjData(scene.model)
    work.qpos[:] = scene.data.qpos
    xpos = work.xpos.copy()  # stale: kinematics never ran on `work`
    views = scene.renderer.views(work)
    np.testing.assert_array_equal(work.xpos, xpos)
    fresh = scene.renderer.views(scene.data)
    assert set(views) == set(C.CAMERAS)
    for cam, view in views.items():
        assert view.depth.shape == view.geom.shape == (H, W)
        assert view.depth.dtype == np.float32 and view.geom.dtype == np.int32
        np.testing.assert_array_equal(view.depth, fresh[cam].depth)
        np.testing.assert_array_equal(view.geom, fresh[cam].geom)
        assert view.geom.min() >= -1 and view.geom.max() < scene.model.ngeom


def test_geoms_map_to_the_assets_that_own_them(scenes):
    scene = scenes[("grasp_fan_block", SEEDS[0])]
    owner = instance_of_geom(scene.model, scene.layout)
    assert owner.shape == (scene.model.ngeom + 1,) and owner[-1] == -1
    for k, asset in enumerate(scene.layout.assets):
        assert set(owner[list(scene.compiled.geom_ids[asset.instance_id])]) == {k}
    assert np.count_nonzero(owner >= 0) == sum(map(len, scene.compiled.geom_ids.values()))
    stray = AssetPlacement("ghost_0", "ball", "red", "site_a", Pose((0.0, 0.0, 1.0)), "floor")
    layout = replace(scene.layout, assets=(stray,))
    with pytest.raises(ValueError, match="no body for asset 'ghost_0'"):
        instance_of_geom(scene.model, layout)


def test_the_known_size_turns_with_the_layouts_orientation():
    dims = {"half_x": 0.1, "half_y": 0.03, "half_z": 0.05}
    upright = AssetPlacement("b", "rect_block", "red", "site_a", Pose((0, 0, 1)), "t", dims)
    np.testing.assert_allclose(known_size(upright), [0.2, 0.06, 0.1])
    s = math.sqrt(0.5)
    turned = AssetPlacement(
        "b", "rect_block", "red", "site_a", Pose((0, 0, 1), (s, 0, 0, s)), "t", dims
    )
    np.testing.assert_allclose(known_size(turned), [0.06, 0.2, 0.1], atol=1e-12)


def test_the_renderer_refuses_a_too_small_buffer_or_unknown_camera(scenes):
    model = scenes[("grasp_bottle", SEEDS[0])].model
    with pytest.raises(ValueError, match="exceeds the model's offscreen buffer 160x120"):
        DepthSegRenderer(model, 320, 240)
    with pytest.raises(ValueError, match="camera 'belly' not in model"):
        DepthSegRenderer(model, W, H, cameras=("belly",))
