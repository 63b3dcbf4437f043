"""The MuJoCo side of perception: depth + segmentation views and the objects they show.

:class:`DepthSegRenderer` renders, for every camera, a metric depth image and a
segmentation image (the geom behind each pixel) of one physics state.  It is the
synchronized :class:`~pipeline.sim.render.MultiViewRenderer` with the ``fast`` preset
(no shadows, reflections or MSAA: a pixel is one surface, so its depth and its label
agree) and the same private scratch ``MjData``: the state's ``qpos`` is copied there,
kinematics recomputed and both images rendered from it, so the simulation's own ``data``
is never touched.  The visual geoms are rendered (the collision proxies stay hidden).

The segmentation stands in for an instance segmenter: it labels each pixel with the
geom MuJoCo drew there, which maps to the geom's body and, for a movable asset, to the
body named by the asset's instance id (the scene compiler's convention, as in
:mod:`pipeline.tasks.contacts`); the category comes from the layout, as a segmenter's
class would.  A real segmenter errs at boundaries and on small objects; this one does not.

:func:`observe` adds :class:`DepthNoise` to each depth image (seeded Gaussian noise whose
standard deviation grows with depth squared, and a fraction of pixels that return no
depth), back-projects every instance's remaining pixels and estimates its box
(:func:`~pipeline.perception.estimate.estimate_from_points`, with the layout's known size)
from the points of all the cameras that see it whole (:mod:`pipeline.perception.visibility`);
an instance no camera sees whole is estimated from its partial views (``partial=True``,
the default: biased toward the part in view) or left out.  An instance whose pixels are
all hidden (behind the partition, out of both views, occluded) has no points and gets no
estimate: nothing here reads an object's true pose.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from pipeline import constants as C
from pipeline.mj import mujoco
from pipeline.perception.camera import Intrinsics, backproject, camera_pose, intrinsics_of
from pipeline.perception.estimate import MIN_POINTS, TRIM, ObjectEstimate, estimate_from_points
from pipeline.perception.visibility import complete
from pipeline.robot.state import quat_to_rot
from pipeline.scene.layout import AssetPlacement, SceneLayout
from pipeline.sim.render import MultiViewRenderer
from pipeline.tasks.geometry import extent

WIDTH, HEIGHT = 160, 120  # default image size: small, for speed on a CPU
_GEOM = int(mujoco.mjtObj.mjOBJ_GEOM)


@dataclass(frozen=True)
class DepthNoise:
    """Depth noise of a range camera: ``d + N(0, (sigma + sigma_per_m2 * d^2)^2)``, and a
    ``dropout`` fraction of pixels (drawn independently) that return no depth."""

    sigma: float = 0.002  # m, at zero range
    sigma_per_m2: float = 0.001  # m per m^2 of depth
    dropout: float = 0.02  # probability that a pixel returns no depth

    def __post_init__(self) -> None:
        for name in ("sigma", "sigma_per_m2"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"DepthNoise: {name} must be finite and >= 0, got {value!r}")
        if not (math.isfinite(self.dropout) and 0.0 <= self.dropout < 1.0):
            raise ValueError(f"DepthNoise: dropout must be in [0, 1), got {self.dropout!r}")

    def apply(self, depth, rng: np.random.Generator) -> np.ndarray:
        """The noisy depth image (float64), NaN where a pixel returns no depth (dropped, or
        a noisy depth that is not positive).  The draws cover every pixel, whatever is in
        view, so one seed gives the same noise for the same image size."""
        d = np.asarray(depth, dtype=float)
        noisy = d + (self.sigma + self.sigma_per_m2 * d**2) * rng.standard_normal(d.shape)
        dropped = rng.random(d.shape) < self.dropout
        return np.where(dropped | ~(noisy > 0.0), np.nan, noisy)


@dataclass(frozen=True, eq=False)
class CameraView:
    """One camera's images of one state, with the camera's pose in that state."""

    name: str
    depth: np.ndarray  # (H, W) float32, metres along the camera's -z axis
    geom: np.ndarray  # (H, W) int32, the geom drawn at each pixel, -1 where none
    intr: Intrinsics
    pos: np.ndarray  # (3,) world
    R: np.ndarray  # (3, 3) columns: camera x (right), y (up), z (backward)


class DepthSegRenderer(MultiViewRenderer):
    """Depth and segmentation images of every camera (a context manager, one GL context).

    Always the ``fast`` preset (the module docstring); :meth:`views` gives the depth and
    segmentation views, the inherited :meth:`render` the RGB images of the same cameras.
    The model's offscreen buffer must be at least ``width x height``
    (``build_scene(..., offscreen=(width, height))``).
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        width: int = WIDTH,
        height: int = HEIGHT,
        cameras: tuple[str, ...] = C.CAMERAS,
    ) -> None:
        super().__init__(model, width, height, "fast", cameras)
        self.intrinsics = {c: intrinsics_of(model, c, self.width, self.height) for c in cameras}

    def views(self, data: mujoco.MjData) -> dict[str, CameraView]:
        """One :class:`CameraView` per camera, all from the state ``data.qpos``."""
        scratch = self.synced(data)
        return {cam: self._view(scratch, cam) for cam in self.cameras}

    def _view(self, scratch: mujoco.MjData, cam: str) -> CameraView:
        renderer = self._renderer
        renderer.update_scene(scratch, camera=cam, scene_option=self._option)
        renderer.enable_depth_rendering()
        depth = renderer.render()
        renderer.enable_segmentation_rendering()
        seg = renderer.render()
        renderer.disable_segmentation_rendering()
        geom = np.where(seg[..., 1] == _GEOM, seg[..., 0], -1).astype(np.int32)
        pos, R = camera_pose(self.model, scratch, cam)
        return CameraView(cam, depth, geom, self.intrinsics[cam], pos, R)


def instance_of_geom(model: mujoco.MjModel, layout: SceneLayout) -> np.ndarray:
    """(ngeom + 1,) index into ``layout.assets`` of the asset owning each geom, -1 for the
    others; the last entry (index -1) is -1, so background pixels map to no asset."""
    owner = np.full(model.ngeom + 1, -1, dtype=int)
    root = model.body_rootid[model.geom_bodyid]
    for k, a in enumerate(layout.assets):
        body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, a.instance_id)
        if body < 0:
            raise ValueError(f"model has no body for asset {a.instance_id!r} of the layout")
        owner[:-1][root == body] = k
    return owner


def known_size(asset: AssetPlacement) -> np.ndarray:
    """Full extents (3,) along the world axes of the asset's box in the layout's orientation.

    The orientation is the layout's: an object turned since then gets a box of the wrong
    aspect (its size along its own axes is still right)."""
    R = quat_to_rot(asset.pose.quat)
    return 2.0 * np.abs(R) @ np.asarray(extent(asset).half, dtype=float)


@dataclass(frozen=True, eq=False)
class Sighting:
    """One instance in one camera's view: its back-projected points, whether it is whole."""

    camera: str
    points: np.ndarray  # (N, 3) world
    eye: np.ndarray  # (3,) the camera's position
    complete: bool  # neither truncated by the frame nor occluded (pipeline.perception.visibility)


def sightings(view: CameraView, depth: np.ndarray, owner: np.ndarray) -> dict[int, Sighting]:
    """Asset index -> :class:`Sighting` of every asset with pixels in ``view``, given the
    view's noisy ``depth`` (NaN where none) and the geom -> asset table ``owner``."""
    label = owner[view.geom]
    out = {}
    for k in np.unique(label[label >= 0]).tolist():
        seg = label == k
        pts = backproject(depth, seg & np.isfinite(depth), view.intr, view.pos, view.R)
        out[k] = Sighting(view.name, pts, view.pos, complete(seg, depth))
    return out


def _chosen(seen: list[Sighting], partial: bool) -> list[Sighting]:
    """The complete sightings when they have enough points; else all of them (``partial``)
    or none."""
    whole = [s for s in seen if s.complete]
    if sum(len(s.points) for s in whole) >= MIN_POINTS:
        return whole
    return seen if partial else []


def estimate_instance(
    asset: AssetPlacement, seen: list[Sighting], t: float, trim: float = TRIM
) -> ObjectEstimate | None:
    """The estimate of one asset from its sightings (all cameras' points pooled; the
    viewpoint is the point-weighted mean camera position), or None."""
    if not seen:
        return None
    weights = [len(s.points) for s in seen]
    if sum(weights) == 0:
        return None
    return estimate_from_points(
        asset.instance_id,
        asset.category,
        np.concatenate([s.points for s in seen]),
        tuple(s.camera for s in seen if len(s.points)),
        t,
        trim=trim,
        size=known_size(asset),
        viewpoint=np.average([s.eye for s in seen], axis=0, weights=weights),
    )


def observe(
    renderer: DepthSegRenderer,
    data: mujoco.MjData,
    layout: SceneLayout,
    t: float,
    noise: DepthNoise,
    rng: np.random.Generator,
    *,
    partial: bool = True,
    trim: float = TRIM,
    views: dict[str, CameraView] | None = None,
) -> list[ObjectEstimate]:
    """Estimates (layout order) of the layout's assets that the cameras see in ``data``.

    An asset's estimate pools the points of the views that show it whole; when none does
    (with enough points), those of its partial views if ``partial``, else it gets none.
    All randomness comes from ``rng``, drawn camera by camera in the renderer's order: the
    same seed gives the same estimates.  ``views``: those :meth:`DepthSegRenderer.views`
    gave for ``data`` already (not rendered again).
    """
    owner = instance_of_geom(renderer.model, layout)
    seen: dict[int, list[Sighting]] = {}
    for view in (views or renderer.views(data)).values():
        for k, s in sightings(view, noise.apply(view.depth, rng), owner).items():
            seen.setdefault(k, []).append(s)
    out = []
    for k in sorted(seen):
        est = estimate_instance(layout.assets[k], _chosen(seen[k], partial), t, trim)
        if est is not None:
            out.append(est)
    return out
