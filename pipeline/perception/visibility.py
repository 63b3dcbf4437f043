"""Is an instance seen whole in one view?  Truncation and occlusion tests on its mask.

Numpy only.  A view of an instance (its segmentation mask and the view's depth image) is
*partial* when part of the instance may be missing from it:

* **truncated** - the mask touches the image border, so the instance may go on outside
  the frame;
* **occluded** - somewhere on the mask's edge the 4-neighbour outside the mask is nearer
  to the camera by more than :data:`OCCLUSION_MARGIN`: something in front hides what
  lies behind it.  The margin keeps the surface an object stands on from counting: at
  160 x 120 pixels and 1-2 m, neighbouring pixels of a table top seen at a grazing angle
  differ by 2-3 cm in depth.  Pixels without depth (NaN: dropped by the sensor) are never
  nearer, so a dropout is not an occluder.

The box of a partial view is biased toward the part in view, and the known-size
completion (:mod:`pipeline.perception.estimate`) cannot tell where the hidden part is.
"""

from __future__ import annotations

import numpy as np

OCCLUSION_MARGIN = 0.05  # m; a neighbour nearer than this is in front of the instance

_NEIGHBOURS = ((0, 1), (0, -1), (1, 0), (-1, 0))


def _check(mask, depth=None) -> tuple[np.ndarray, np.ndarray | None]:
    mask = np.asarray(mask)
    if mask.ndim != 2 or mask.dtype != bool:
        raise ValueError(f"mask must be a 2-D bool image, got {mask.dtype} {mask.shape}")
    if depth is not None:
        depth = np.asarray(depth, dtype=float)
        if depth.shape != mask.shape:
            raise ValueError(f"depth image shape {depth.shape} != mask shape {mask.shape}")
    return mask, depth


def truncated(mask) -> bool:
    """Whether the mask (H, W) touches the image border."""
    mask, _ = _check(mask)
    return bool(mask[0].any() or mask[-1].any() or mask[:, 0].any() or mask[:, -1].any())


def occluded(mask, depth, margin: float = OCCLUSION_MARGIN) -> bool:
    """Whether a 4-neighbour just outside the mask is nearer than the mask's pixel by more
    than ``margin`` (depth (H, W) in metres, NaN where there is none)."""
    mask, depth = _check(mask, depth)
    if not margin >= 0:
        raise ValueError(f"occlusion margin must be >= 0, got {margin}")
    h, w = mask.shape
    inside = np.pad(mask, 1)  # outside the image counts as outside the mask...
    near = np.pad(depth, 1, constant_values=np.inf)  # ...but never as nearer
    for dy, dx in _NEIGHBOURS:
        nb_inside = inside[1 + dy : 1 + dy + h, 1 + dx : 1 + dx + w]
        nb_depth = near[1 + dy : 1 + dy + h, 1 + dx : 1 + dx + w]
        if np.any(mask & ~nb_inside & (nb_depth < depth - margin)):  # NaN compares False
            return True
    return False


def complete(mask, depth, margin: float = OCCLUSION_MARGIN) -> bool:
    """Whether the view shows the instance whole: neither truncated nor occluded."""
    return not truncated(mask) and not occluded(mask, depth, margin)
