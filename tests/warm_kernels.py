"""Every cached numba kernel compiled once, before the test processes start.

On a clean clone no kernel is cached yet, so each pytest-xdist worker and each stage
process of the smoke DAG that plans or realizes would compile the same kernels on its
own (about 35 s of one core each).  ``tests/conftest.py`` runs this module first, in the
controller, when nothing is cached: the workers then load the kernels from
``__pycache__``, and so does the smoke DAG, whose copy of the tree takes them along.

    python -m tests.warm_kernels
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


def warm() -> None:
    """Plan one skill (MINCO, the fused penalties, the scene distances), one transfer
    through a corridor of two boxes (the corridor penalty), and realize one chunk
    (:func:`pipeline.runtime.realization.warm.warm_once`: the tracking, progress and
    clearance kernels)."""
    import numpy as np

    from pipeline.planning.bounds import BaseBounds
    from pipeline.planning.corridor import plan_corridor_transfer
    from pipeline.planning.polytope import Polyhedron
    from pipeline.runtime.realization.warm import warm_once
    from pipeline.runtime.settings import runtime_settings
    from tests.expert.plans import planned
    from tests.runtime import support as S

    planned("grasp_bottle", 0)
    start, goal = np.zeros((4, 3)), np.zeros((4, 3))
    start[0], goal[0] = [0.5, 0.5, 1.0], [2.5, 1.5, 1.0]
    boxes = [
        Polyhedron.box([0, 0, 0.2], [2, 1, 2], "a"),
        Polyhedron.box([1.5, 0, 0.2], [3, 2, 2], "b"),
    ]
    plan_corridor_transfer(start, goal, boxes, BaseBounds(v_max=2.0, a_max=3.0))
    runtime = runtime_settings(S.runtime_config())
    warm_once(runtime.config, *runtime.limits(None))


def warm_in_a_process() -> float:
    """:func:`warm` in a child process (its numba and mujoco stay out of this one); the
    seconds it took."""
    t0 = time.monotonic()
    subprocess.run([sys.executable, "-m", "tests.warm_kernels"], cwd=REPO, check=True)
    return time.monotonic() - t0


if __name__ == "__main__":
    warm()
