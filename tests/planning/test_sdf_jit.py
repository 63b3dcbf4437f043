"""The compiled scene distances and clearance penalty (``_sdf_jit``) against numpy."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.planning import jitswitch
from pipeline.planning.sdf import OrientedBox, Plane, SceneGeometry, quat_to_matrix
from tests.planning.helpers import both_paths

pytestmark = pytest.mark.skipif(not jitswitch.available(), reason="needs numba")


def _scene(rng, n_boxes=5, planes=True) -> SceneGeometry:
    boxes = [
        OrientedBox(
            rng.uniform(-0.8, 0.8, 3), quat_to_matrix(rng.normal(size=4)), rng.uniform(0.05, 0.5, 3)
        )
        for _ in range(n_boxes)
    ]
    return SceneGeometry(boxes, [Plane([0.1, 0.0, 1.0], -0.6), Plane([1, 1, 0], -2.0)] * planes)


def _points(rng, scene, n=300):
    pts = rng.uniform(-1.2, 1.2, (n, 3))
    for i, b in enumerate(scene.boxes[:3]):  # on a box's centre (ties: the first axis wins)
        pts[i] = b.center
        pts[3 + i] = b.center + b.rotation[:, 1] * 1e-3  # inside, near the centre
    return pts.reshape(10, -1, 3)


@pytest.mark.parametrize(("n_boxes", "planes"), [(5, True), (5, False), (0, True), (1, False)])
def test_the_kernels_give_numpys_distances_and_gradients(n_boxes, planes):
    rng = np.random.default_rng(n_boxes + 10 * planes)
    scene = _scene(rng, n_boxes, planes)
    pts = _points(rng, scene)
    (d, g), (d_ref, g_ref) = both_paths(lambda: scene.signed_distance_and_grad(pts))
    nb = len(scene.boxes)  # a box's distance: the same operations in the same order
    np.testing.assert_array_equal(d[..., :nb], d_ref[..., :nb])
    np.testing.assert_allclose(d[..., nb:], d_ref[..., nb:], rtol=0, atol=1e-15)  # numpy: @
    np.testing.assert_allclose(g, g_ref, rtol=0, atol=1e-15)
    only, _ = both_paths(lambda: scene.signed_distance(pts))
    np.testing.assert_array_equal(only, d)
    assert d.shape == (*pts.shape[:-1], scene.n_obstacles) and g.shape == (*d.shape, 3)


def test_the_kernels_refuse_what_numpy_refuses():
    scene = _scene(np.random.default_rng(0))
    with jitswitch.enabled(True):
        with pytest.raises(ValueError, match="finite with shape"):
            scene.signed_distance(np.array([[0.0, np.nan, 0.0]]))
        with pytest.raises(ValueError, match="finite with shape"):
            scene.signed_distance_and_grad(np.zeros((4, 2)))
