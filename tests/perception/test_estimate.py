"""ObjectEstimate's contract and the robust box of a point set (pure numpy)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from pipeline.perception.estimate import (
    MIN_POINTS,
    ObjectEstimate,
    complete_to_size,
    estimate_from_points,
    trimmed_extent,
)


def _estimate(**over) -> ObjectEstimate:
    fields = dict(
        instance="rect_block_0",
        category="rect_block",
        centre=(1.0, -2.0, 0.8),
        half=(0.025, 0.025, 0.05),
        n_points=120,
        cameras=("base", "wrist"),
        t=1.25,
    )
    return ObjectEstimate(**{**fields, **over})


def _box_surface(rng, centre, half, n=600) -> np.ndarray:
    """Points spread over the six faces of an axis-aligned box."""
    u = rng.uniform(-1.0, 1.0, (n, 3))
    axis = rng.integers(0, 3, n)
    u[np.arange(n), axis] = rng.choice([-1.0, 1.0], n)
    return np.asarray(centre) + u * np.asarray(half)


def test_the_record_round_trips_through_json_text():
    est = _estimate()
    again = ObjectEstimate.from_json(json.loads(json.dumps(est.to_json())))
    assert again == est
    assert isinstance(again.centre, tuple) and isinstance(again.cameras, tuple)


def test_the_record_normalises_sequences_to_tuples_of_floats():
    est = _estimate(centre=np.array([1, 2, 3]), half=[0, 0, 0], cameras=["base"])
    assert est.centre == (1.0, 2.0, 3.0) and type(est.centre[0]) is float
    assert est.cameras == ("base",)


@pytest.mark.parametrize(
    ("over", "match"),
    [
        ({"centre": (0.0, float("nan"), 0.0)}, "'rect_block_0': centre contains NaN"),
        ({"half": (0.1, -0.01, 0.1)}, "half extents must be >= 0"),
        ({"half": (0.1, 0.1)}, "half must have 3 values"),
        ({"n_points": 0}, "n_points must be >= 1"),
        ({"n_points": 2.5}, "n_points must be an integer"),
        ({"cameras": ()}, "cameras must be non-empty names"),
        ({"t": float("inf")}, "t must be finite"),
        ({"instance": ""}, "instance must be a non-empty str"),
        ({"category": ""}, "category must be a non-empty str"),
    ],
)
def test_the_record_refuses_bad_values(over, match):
    with pytest.raises(ValueError, match=match):
        _estimate(**over)


def test_from_json_names_missing_and_unknown_keys():
    d = _estimate().to_json()
    del d["t"]
    d["colour"] = "red"
    with pytest.raises(ValueError, match=r"missing keys \['t'\], unknown keys \['colour'\]"):
        ObjectEstimate.from_json(d)


def test_the_trimmed_extent_ignores_a_few_outliers():
    rng = np.random.default_rng(0)
    pts = rng.uniform(-0.1, 0.1, (1000, 3))
    pts[:10] = 5.0  # 1 % wild points
    lo, hi = trimmed_extent(pts, 0.05)
    np.testing.assert_allclose(lo, -0.09, atol=0.01)
    np.testing.assert_allclose(hi, 0.09, atol=0.01)
    _, hi0 = trimmed_extent(pts, 0.0)
    np.testing.assert_allclose(hi0, 5.0)
    with pytest.raises(ValueError, match=r"trim must be in \[0, 0.5\), got 0.5"):
        trimmed_extent(pts, 0.5)


def test_an_estimate_is_the_middle_of_the_robust_extent():
    rng = np.random.default_rng(1)
    centre, half = np.array([0.5, -1.0, 0.9]), np.array([0.03, 0.05, 0.08])
    pts = _box_surface(rng, centre, half)
    est = estimate_from_points("b", "rect_block", pts, ("base",), 2.0)
    assert est is not None and est.n_points == len(pts) and est.t == 2.0
    np.testing.assert_allclose(est.centre, centre, atol=0.004)
    # the trimmed extent is a lower bound (here a sixth of the points lie on each face)
    assert np.all(np.asarray(est.half) <= half + 1e-9)
    assert np.all(np.asarray(est.half) > 0.85 * half)


def test_too_few_points_give_no_estimate():
    pts = np.zeros((MIN_POINTS - 1, 3))
    assert estimate_from_points("b", "ball", pts, ("base",), 0.0) is None
    assert estimate_from_points("b", "ball", np.zeros((MIN_POINTS, 3)), ("base",), 0.0)


def test_the_known_size_moves_a_visible_face_back_to_the_box_centre():
    """A camera on the -x side sees only the box's x = -hx face: the points' middle is on
    that face; with the known size the centre goes back by hx, away from the camera."""
    rng = np.random.default_rng(2)
    centre, half = np.array([2.0, 0.5, 1.0]), np.array([0.05, 0.04, 0.06])
    face = centre + np.c_[np.full(400, -half[0]), rng.uniform(-1, 1, (400, 2)) * half[1:]]
    eye = np.array([0.0, 0.5, 1.0])
    raw = estimate_from_points("b", "rect_block", face, ("base",), 0.0)
    assert raw.centre[0] == pytest.approx(centre[0] - half[0], abs=1e-9)
    est = estimate_from_points(
        "b", "rect_block", face, ("base",), 0.0, size=2 * half, viewpoint=eye
    )
    np.testing.assert_allclose(est.centre, centre, atol=0.004)
    np.testing.assert_allclose(est.half, half)


def test_an_axis_the_points_cover_is_not_moved():
    rng = np.random.default_rng(3)
    centre, half = np.array([2.0, 0.5, 1.0]), np.array([0.05, 0.04, 0.06])
    pts = _box_surface(rng, centre, half)
    est = estimate_from_points(
        "b", "rect_block", pts, ("base",), 0.0, size=2 * half, viewpoint=(0.0, 0.0, 3.0)
    )
    np.testing.assert_allclose(est.centre, centre, atol=0.004)


def test_the_uncovered_part_goes_behind_in_proportion_to_the_view():
    centre, width = np.zeros(3), np.array([0.1, 0.2, 0.0])
    size = np.array([0.2, 0.2, 0.2])
    view = np.array([3.0, 0.0, -4.0])  # unit (0.6, 0, -0.8)
    c, h = complete_to_size(centre, width, size, view)
    np.testing.assert_allclose(c, [0.5 * 0.1 * 0.6, 0.0, -0.5 * 0.2 * 0.8])
    np.testing.assert_allclose(h, 0.5 * size)
    c, _ = complete_to_size(centre, np.full(3, 0.3), size, view)  # wider than known: kept
    np.testing.assert_allclose(c, centre)


def test_clear_errors_for_bad_inputs():
    pts = np.zeros((30, 3))
    with pytest.raises(ValueError, match=r"instance 'b': points must have shape \(N, 3\)"):
        estimate_from_points("b", "ball", np.zeros((30, 2)), ("base",), 0.0)
    bad = pts.copy()
    bad[3, 1] = np.nan
    with pytest.raises(ValueError, match="instance 'b': points contain NaN"):
        estimate_from_points("b", "ball", bad, ("base",), 0.0)
    with pytest.raises(ValueError, match="instance 'b': a known size needs the viewpoint"):
        estimate_from_points("b", "ball", pts, ("base",), 0.0, size=(0.1, 0.1, 0.1))
    with pytest.raises(ValueError, match="instance 'b': size must be >= 0"):
        estimate_from_points(
            "b", "ball", pts, ("base",), 0.0, size=(0.1, -0.1, 0.1), viewpoint=(0, 0, 0)
        )
