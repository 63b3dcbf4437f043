"""The compiled whole-body clearance penalty (``_clearance_jit``) against numpy."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.expert.obstacles import CollisionGroup, GroupedCollisionPenalty, planning_params
from pipeline.planning import jitswitch
from pipeline.planning.penalties import CubicHinge, SmoothL1
from pipeline.robot.params import DEFAULT_PARAMS
from pipeline.scene.randomiser import layout_for_seed
from tests.planning.helpers import assert_matches_numpy, both_paths, whole_body_trajs
from tests.planning.test_penalties import K
from tests.planning.test_sdf_jit import _scene

pytestmark = pytest.mark.skipif(not jitswitch.available(), reason="needs numba")


def _penalty(rng, fn, held: bool):
    layout = layout_for_seed("water_plant", 0)
    params, sets = planning_params(DEFAULT_PARAMS, layout.asset(layout.held_id) if held else None)
    groups = (
        CollisionGroup("near/body", _scene(rng, 4, False), sets.body, 0.3),
        CollisionGroup("near/grip", _scene(rng, 3, True), sets.gripper + sets.held, 0.2),
        CollisionGroup("far/all", _scene(rng, 2, True), sets.all, 0.25),
        CollisionGroup("planes", _scene(rng, 0, True), sets.arm, 0.1),
    )
    return GroupedCollisionPenalty(groups, params, weight=2.0, fn=fn)


@pytest.mark.parametrize("held", [True, False], ids=["held", "empty"])
@pytest.mark.parametrize("fn", [SmoothL1(0.05), CubicHinge()], ids=["smooth_l1", "cubic"])
def test_the_compiled_clearance_penalty_equals_numpy(fn, held):
    rng = np.random.default_rng(3 + held)
    pen, trajs = _penalty(rng, fn, held), whole_body_trajs(rng, n=3, spread=0.3)
    fast, ref = both_paths(lambda: pen.cost_and_grad(trajs, K))
    assert ref.cost > 0.0  # the spheres come within the margins
    assert fast.cost == pytest.approx(ref.cost, rel=1e-13)
    for name in trajs:
        assert_matches_numpy(fast.grad_coeffs[name], ref.grad_coeffs[name], name, tol=1e-12)
    assert_matches_numpy(fast.grad_durations, ref.grad_durations, "durations", tol=1e-12)


def test_the_compiled_penalty_refuses_free_fall_as_numpy_does():
    rng = np.random.default_rng(0)
    pen = _penalty(rng, SmoothL1(0.05), True)
    samples = {
        "base": [np.zeros((1, 2, 3)), np.zeros((1, 2, 3)), np.tile([0.0, 0.0, -9.81], (1, 2, 1))],
        "yaw": [np.zeros((1, 2, 1))],
        "arm": [np.zeros((1, 2, 3))],
    }
    for jit in (True, False):
        with jitswitch.enabled(jit), pytest.raises(ValueError, match="free fall"):
            pen.evaluate(samples)
