"""Every cached numba kernel compiled once, before the test processes start.

On a clean clone no kernel is cached yet, so each pytest-xdist worker and each stage
process of the smoke DAG that plans or realizes would compile the same kernels on its
own (about 35 s of one core each).  ``tests/conftest.py`` runs this module first, in the
controller, when nothing is cached: the workers then load the kernels from
``__pycache__``, and so does the smoke DAG, whose copy of the tree takes them along.

    python -m tests.warm_kernels [core | clearance | rest ...]   (none named: all three)
"""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent


def cached() -> bool:
    """Whether any numba kernel of the tree has a cache index already."""
    return any(REPO.glob("pipeline/**/__pycache__/*.nbi"))


def warm_core() -> None:
    """MINCO, the fused penalties and the corridor penalty (a transfer through a corridor of
    two boxes), and the tracking and progress terms (a realization with no obstacle)."""
    import numpy as np

    from pipeline.planning.bounds import BaseBounds
    from pipeline.planning.corridor import plan_corridor_transfer
    from pipeline.planning.polytope import Polyhedron
    from pipeline.runtime.realization import realize as R
    from tests.runtime import support as S

    start, goal = np.zeros((4, 3)), np.zeros((4, 3))
    start[0], goal[0] = [0.5, 0.5, 1.0], [2.5, 1.5, 1.0]
    boxes = [
        Polyhedron.box([0, 0, 0.2], [2, 1, 2], "a"),
        Polyhedron.box([1.5, 0, 0.2], [3, 2, 2], "b"),
    ]
    plan_corridor_transfer(start, goal, boxes, BaseBounds(v_max=2.0, a_max=3.0))
    path = S.make_path()
    head = S.state_on(path, 0.55, rate=0.9)
    R.ProgressProblem(path, head, 0.55, 0.8, 0.25, S.limits(), S.runtime_config().realize).solve()


def warm_clearance() -> None:
    """The scene distances and the whole-body clearance penalty on random trajectories."""
    import numpy as np

    from pipeline.expert.obstacles import CollisionGroup, GroupedCollisionPenalty, planning_params
    from pipeline.robot.params import DEFAULT_PARAMS
    from tests.planning.helpers import whole_body_trajs
    from tests.planning.test_sdf_jit import _scene

    rng = np.random.default_rng(0)
    params, sets = planning_params(DEFAULT_PARAMS)
    scene = _scene(rng, 3, True)
    group = CollisionGroup("warm", scene, sets.all, 0.2)
    GroupedCollisionPenalty((group,), params).cost_and_grad(whole_body_trajs(rng), 6)
    points = rng.uniform(-1.0, 1.0, (4, 5, 3))
    scene.signed_distance(points)
    scene.signed_distance_and_grad(points)


def warm() -> None:
    """Plan one skill (every planning kernel) and realize one chunk beside a wall above a
    table (:func:`pipeline.runtime.realization.warm.warm_once`): whatever the two parts
    before left to compile."""
    from pipeline.runtime.realization.warm import warm_once
    from pipeline.runtime.settings import runtime_settings
    from tests.expert.plans import planned
    from tests.runtime import support as S

    planned("grasp_bottle", 0)
    runtime = runtime_settings(S.runtime_config())
    warm_once(runtime.config, *runtime.limits(None))


PARTS = {"core": warm_core, "clearance": warm_clearance, "rest": warm}


def warm_in_a_process() -> float:
    """The kernels compiled in child processes (their numba and mujoco stay out of this
    one): :func:`warm_core` and :func:`warm_clearance` side by side (independent kernel
    modules, one core each), then :func:`warm`; the seconds it took."""
    t0 = time.monotonic()
    cmd = [sys.executable, "-m", "tests.warm_kernels"]
    side = [subprocess.Popen([*cmd, part], cwd=REPO) for part in ("core", "clearance")]
    if any(p.wait() for p in side):
        raise RuntimeError("tests.warm_kernels: a part failed (its traceback is above)")
    subprocess.run([*cmd, "rest"], cwd=REPO, check=True)
    return time.monotonic() - t0


if __name__ == "__main__":
    for name in sys.argv[1:] or PARTS:  # no part named: every part, one after the other
        PARTS[name]()
