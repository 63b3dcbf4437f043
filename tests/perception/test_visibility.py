"""Truncation and occlusion tests of an instance's mask (pure numpy)."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.perception.visibility import OCCLUSION_MARGIN, complete, occluded, truncated


def _scene(h=20, w=30):
    """A background at 3 m and an object at 1.5 m in rows 5-9, columns 10-19."""
    depth = np.full((h, w), 3.0)
    mask = np.zeros((h, w), bool)
    mask[5:10, 10:20] = True
    depth[mask] = 1.5
    return mask, depth


def test_an_object_in_front_of_its_background_is_complete():
    mask, depth = _scene()
    assert not truncated(mask) and not occluded(mask, depth) and complete(mask, depth)


@pytest.mark.parametrize("edge", ["top", "bottom", "left", "right"])
def test_a_mask_on_the_image_border_is_truncated(edge):
    mask, depth = _scene()
    rows, cols = {"top": (0, 12), "bottom": (-1, 12), "left": (7, 0), "right": (7, -1)}[edge]
    mask[rows, cols] = True
    assert truncated(mask) and not complete(mask, depth)


def test_something_nearer_next_to_the_mask_occludes_it():
    mask, depth = _scene()
    depth[5:10, 20] = 1.0  # a post in front of the object's right edge
    assert occluded(mask, depth) and not complete(mask, depth)


def test_a_nearer_neighbour_within_the_margin_is_the_surface_it_stands_on():
    mask, depth = _scene()
    depth[10, 10:20] = 1.5 - 0.5 * OCCLUSION_MARGIN  # the table just in front of its foot
    assert not occluded(mask, depth)
    depth[10, 15] = 1.5 - 2.0 * OCCLUSION_MARGIN
    assert occluded(mask, depth)


def test_pixels_without_depth_never_occlude():
    mask, depth = _scene()
    depth[5:10, 20] = np.nan  # dropped neighbours
    depth[6, 12] = np.nan  # and a dropped pixel of the object itself
    assert not occluded(mask, depth)


def test_clear_errors():
    mask, depth = _scene()
    with pytest.raises(ValueError, match="mask must be a 2-D bool image, got int64"):
        truncated(mask.astype(np.int64))
    with pytest.raises(ValueError, match=r"depth image shape \(20, 29\) != mask shape \(20, 30\)"):
        occluded(mask, depth[:, 1:])
    with pytest.raises(ValueError, match="occlusion margin must be >= 0"):
        occluded(mask, depth, -0.01)
