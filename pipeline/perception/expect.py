"""Where an object should be seen: the graph's belief against what the views show.

An online update marks an object *unseen* only where a camera should have seen it
(:func:`pipeline.scenegraph.graph.update.update_graph`'s ``expected``): not because it
is behind the partition, out of frame or behind the robot's own arm.  A believed object
(its centre and the radius of the sphere around it) is expected in a view when its
centre projects inside the image, in front of the camera, and the surface the view shows
at that pixel is not nearer than the object's own front (its centre's depth less its
radius) by more than ``margin``: had it been there, that pixel would show it, and a
farther surface there (the table top it left, the floor) says it is not.  A pixel
without depth is no evidence either way.  Numpy only.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping

import numpy as np

from pipeline.perception.camera import project
from pipeline.perception.visibility import OCCLUSION_MARGIN

MIN_RANGE = 0.1  # m: nearer than this, the centre is too close to the lens to judge


def expected_in_view(
    views: Iterable, believed: Mapping[str, tuple], margin: float = OCCLUSION_MARGIN
) -> set[str]:
    """The ids of ``believed`` (id -> (centre (3,), radius)) that some view of ``views``
    (:class:`~pipeline.perception.observe.CameraView`) should show (module doc)."""
    if not margin >= 0:
        raise ValueError(f"expected_in_view: margin must be >= 0, got {margin}")
    if not believed:
        return set()
    ids = list(believed)
    centres = np.array([np.asarray(believed[k][0], float) for k in ids]).reshape(-1, 3)
    radii = np.array([float(believed[k][1]) for k in ids])
    if not (np.all(np.isfinite(centres)) and np.all(radii >= 0)):
        raise ValueError("expected_in_view: centres must be finite and radii >= 0")
    out: set[str] = set()
    for view in views:
        uv, d = project(centres, view.intr, view.pos, view.R)
        h, w = view.depth.shape
        front = d - radii
        ok = (d > MIN_RANGE) & np.all(np.isfinite(uv), axis=1)
        for k in np.flatnonzero(ok):
            u, v = int(np.floor(uv[k, 0])), int(np.floor(uv[k, 1]))
            if 0 <= u < w and 0 <= v < h:
                shown = float(view.depth[v, u])
                if np.isfinite(shown) and shown > 0 and shown >= front[k] - margin:
                    out.add(ids[k])
    return out
