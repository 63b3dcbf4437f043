"""Ground truth for judging the estimates: an instance's true box in the simulated state.

The one module of this package that reads true poses; it is for tests and benchmarks,
and the estimating modules (``estimate``, ``camera``, ``visibility``, ``observe``) never
import it (``tests/perception/test_truth.py`` checks).  The truth is the axis-aligned
world box of the vertices of an instance's visual meshes (group 2, what the cameras
render) placed by the state's ``geom_xpos`` / ``geom_xmat``: exact for what was drawn,
where the layout's extents (:func:`pipeline.tasks.geometry.extent`) leave out parts
such as a cup's handle or a pot's foliage.
"""

from __future__ import annotations

import numpy as np

from pipeline.mj import mujoco

VISUAL_GROUP = 2  # the scene compiler's group of visual geoms


def true_box(
    model: mujoco.MjModel, data: mujoco.MjData, body: int
) -> tuple[np.ndarray, np.ndarray]:
    """(centre (3,), half extents (3,)) of the world box of a body's visual meshes in
    ``data`` (whose kinematics must be current: ``mj_forward`` or ``mj_kinematics``)."""
    pts = []
    for g in np.flatnonzero((model.geom_bodyid == body) & (model.geom_group == VISUAL_GROUP)):
        if model.geom_type[g] != mujoco.mjtGeom.mjGEOM_MESH:
            raise ValueError(f"body {model.body(body).name!r}: visual geom {g} is not a mesh")
        mesh = model.geom_dataid[g]
        adr, n = model.mesh_vertadr[mesh], model.mesh_vertnum[mesh]
        local = model.mesh_vert[adr : adr + n]
        pts.append(data.geom_xpos[g] + local @ data.geom_xmat[g].reshape(3, 3).T)
    if not pts:
        raise ValueError(f"body {model.body(body).name!r} has no visual mesh")
    pts = np.concatenate(pts)
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    return 0.5 * (lo + hi), 0.5 * (hi - lo)
