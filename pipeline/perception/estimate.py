"""One object as the cameras saw it, and the robust box of a back-projected point set.

Pure numpy.  :class:`ObjectEstimate` is the record other code imports (JSON-safe through
:meth:`ObjectEstimate.to_json` / :meth:`ObjectEstimate.from_json`).
:func:`estimate_from_points` turns the world points of one segmented instance into an
axis-aligned box:

1. **Robust extent.**  Per world axis, the ``trim`` and ``1 - trim`` quantiles of the
   points bound the extent, so a few stray points (noisy depth at a silhouette, a
   mis-segmented pixel) do not stretch the box; the centre is the middle of that extent.
2. **Known size (optional).**  A camera sees only the surface facing it, so the extent of
   the points is a lower bound on the object's size and their middle lies on the near
   side, biased toward the camera.  Given the object's full size along the world axes
   (``size``, e.g. from the layout's attributes) and where the points were seen from
   (``viewpoint``), the box takes the known size and its centre moves away from the
   camera: per axis ``i`` the part of the size the points do not cover,
   ``missing_i = max(size_i - width_i, 0)``, is put behind in proportion to the unit
   viewing direction ``n = (centroid - viewpoint) / |centroid - viewpoint|``, so the
   centre moves by ``missing_i * n_i / 2``.  Along the line of sight the uncovered part is
   the hidden back (a cylinder seen from the side, a face seen head-on); across it, an
   uncovered part is more likely cut off by the frame or an occluder, whose side the
   points do not tell, so it does not move the centre.  An axis the points span fully (a
   box seen over a corner, a footprint seen from above) does not move either.  Since the
   trimmed width of a uniformly covered extent is ``1 - 2 trim`` of the full one, the
   width is first widened by that factor (step 1's box is left as the points support it).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

MIN_POINTS = 20  # fewer back-projected points than this give no estimate
TRIM = 0.05  # fraction of the points trimmed at each end of each axis

_FIELDS = ("instance", "category", "centre", "half", "n_points", "cameras", "t")


def _vec3(label: str, name: str, value) -> tuple[float, float, float]:
    a = np.asarray(value, dtype=float)
    if a.shape != (3,):
        raise ValueError(f"{label}: {name} must have 3 values, got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{label}: {name} contains NaN or inf: {a.tolist()}")
    return float(a[0]), float(a[1]), float(a[2])


@dataclass(frozen=True)
class ObjectEstimate:
    """One object instance as the cameras saw it at time ``t`` (world frame, metres)."""

    instance: str  # the asset id (e.g. "rect_block_0"), from the segmentation
    category: str  # the asset's category (from the layout, as an instance segmenter's class)
    centre: tuple[float, float, float]  # estimated centre of the instance's extent
    half: tuple[float, float, float]  # estimated half extents (axis-aligned, world)
    n_points: int  # back-projected points that support it
    cameras: tuple[str, ...]  # which cameras saw it
    t: float  # simulation time of the observation

    def __post_init__(self) -> None:
        if not isinstance(self.instance, str) or not self.instance:
            raise ValueError(f"ObjectEstimate: instance must be a non-empty str: {self.instance!r}")
        label = f"ObjectEstimate {self.instance!r}"
        if not isinstance(self.category, str) or not self.category:
            raise ValueError(f"{label}: category must be a non-empty str: {self.category!r}")
        object.__setattr__(self, "centre", _vec3(label, "centre", self.centre))
        half = _vec3(label, "half", self.half)
        if min(half) < 0:
            raise ValueError(f"{label}: half extents must be >= 0, got {half}")
        object.__setattr__(self, "half", half)
        if isinstance(self.n_points, bool) or int(self.n_points) != self.n_points:
            raise ValueError(f"{label}: n_points must be an integer, got {self.n_points!r}")
        if self.n_points < 1:
            raise ValueError(f"{label}: n_points must be >= 1, got {self.n_points}")
        object.__setattr__(self, "n_points", int(self.n_points))
        cameras = (self.cameras,) if isinstance(self.cameras, str) else tuple(self.cameras)
        if not cameras or not all(isinstance(c, str) and c for c in cameras):
            raise ValueError(f"{label}: cameras must be non-empty names, got {self.cameras!r}")
        object.__setattr__(self, "cameras", cameras)
        if not math.isfinite(float(self.t)):
            raise ValueError(f"{label}: t must be finite, got {self.t!r}")
        object.__setattr__(self, "t", float(self.t))

    def to_json(self) -> dict:
        """A plain, JSON-safe dict (lists for the vectors and cameras)."""
        return {
            "instance": self.instance,
            "category": self.category,
            "centre": list(self.centre),
            "half": list(self.half),
            "n_points": self.n_points,
            "cameras": list(self.cameras),
            "t": self.t,
        }

    @classmethod
    def from_json(cls, d: dict) -> ObjectEstimate:
        """The estimate :meth:`to_json` wrote; a missing or unknown key is an error."""
        if not isinstance(d, dict):
            raise ValueError(f"ObjectEstimate.from_json: expected a dict, got {type(d).__name__}")
        missing, unknown = set(_FIELDS) - set(d), set(d) - set(_FIELDS)
        if missing or unknown:
            raise ValueError(
                f"ObjectEstimate.from_json {d.get('instance')!r}: missing keys "
                f"{sorted(missing)}, unknown keys {sorted(unknown)}"
            )
        return cls(
            instance=d["instance"],
            category=d["category"],
            centre=tuple(d["centre"]),
            half=tuple(d["half"]),
            n_points=d["n_points"],
            cameras=tuple(d["cameras"]),
            t=d["t"],
        )


def _points(instance: str, points) -> np.ndarray:
    p = np.asarray(points, dtype=float)
    if p.ndim != 2 or p.shape[1] != 3:
        raise ValueError(f"instance {instance!r}: points must have shape (N, 3), got {p.shape}")
    if not np.all(np.isfinite(p)):
        raise ValueError(f"instance {instance!r}: points contain NaN or inf")
    return p


def trimmed_extent(points: np.ndarray, trim: float = TRIM) -> tuple[np.ndarray, np.ndarray]:
    """(lower (3,), upper (3,)): the ``trim`` and ``1 - trim`` quantiles per axis."""
    if not 0.0 <= trim < 0.5:
        raise ValueError(f"trim must be in [0, 0.5), got {trim}")
    lo, hi = np.quantile(points, [trim, 1.0 - trim], axis=0)
    return lo, hi


def complete_to_size(
    centre: np.ndarray, width: np.ndarray, size, view: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """(centre, half) of the box of the known ``size`` (3,) grown from the points' box.

    ``width`` (3,) is the (de-biased) width the points span per axis and ``view`` the
    viewing direction (centroid - viewpoint); the uncovered part of each axis goes behind
    in proportion to the unit view's component along it (the module docstring's step 2).
    A zero ``view`` moves nothing.
    """
    size = np.asarray(size, dtype=float)
    norm = float(np.linalg.norm(view))
    n = view / norm if norm > 0 else np.zeros(3)
    missing = np.maximum(size - width, 0.0)
    return centre + 0.5 * missing * n, 0.5 * size


def estimate_from_points(
    instance: str,
    category: str,
    points,
    cameras: Sequence[str],
    t: float,
    *,
    trim: float = TRIM,
    size=None,
    viewpoint=None,
) -> ObjectEstimate | None:
    """The :class:`ObjectEstimate` of one instance's world points (N, 3), or None.

    None when fewer than :data:`MIN_POINTS` points support it.  ``size`` (3,), the
    instance's full extents along the world axes, with ``viewpoint`` (3,), where the
    points were seen from (the point-weighted mean of the cameras' positions), moves the
    centre away from the camera so that the box has that size (module docstring).
    """
    p = _points(instance, points)
    if len(p) < MIN_POINTS:
        return None
    lo, hi = trimmed_extent(p, trim)
    centre, half = 0.5 * (lo + hi), 0.5 * (hi - lo)
    if size is not None:
        full = np.asarray(_vec3(f"instance {instance!r}", "size", size))
        if min(full) < 0:
            raise ValueError(f"instance {instance!r}: size must be >= 0, got {full.tolist()}")
        if viewpoint is None:
            raise ValueError(f"instance {instance!r}: a known size needs the viewpoint")
        eye = np.asarray(_vec3(f"instance {instance!r}", "viewpoint", viewpoint))
        width = 2.0 * half / (1.0 - 2.0 * trim)
        centre, half = complete_to_size(centre, width, full, p.mean(axis=0) - eye)
    return ObjectEstimate(instance, category, tuple(centre), tuple(half), len(p), cameras, t)
