"""Synchronized offscreen rendering of the base and wrist cameras.

Both images of a pair come from one physics state: :meth:`MultiViewRenderer.render`
copies the generalized positions of an ``MjData`` into a private scratch
``MjData``, recomputes kinematics there (after ``mj_step`` the body poses in
``data`` lag ``qpos`` by one step) and renders every camera from it.  The
simulation's own ``data`` is never touched, so rendering cannot change the
physics trajectory.  Two presets trade fidelity for speed; on a CPU (Mesa
llvmpipe through EGL) MuJoCo's default 4096 shadow map makes a frame about 25x
slower, so:

* ``quality``: shadows (4096 map), reflections, 4x MSAA -- for figures;
* ``fast``: no shadows, no reflections, no MSAA -- for datasets and tests.

The smoke and default presets use ``fast``; the paper preset may use either
(its render config says which).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipeline import constants as C
from pipeline.mj import mujoco


@dataclass(frozen=True)
class RenderPreset:
    """Renderer settings that matter for speed and look."""

    name: str
    shadows: bool
    reflections: bool
    msaa_samples: int
    shadow_size: int = 4096

    def __post_init__(self) -> None:
        if self.msaa_samples < 0:
            raise ValueError(f"RenderPreset {self.name!r}: msaa_samples must be >= 0")
        if self.shadow_size < 0:
            raise ValueError(f"RenderPreset {self.name!r}: shadow_size must be >= 0")


PRESETS = {
    "quality": RenderPreset("quality", shadows=True, reflections=True, msaa_samples=4),
    "fast": RenderPreset("fast", shadows=False, reflections=False, msaa_samples=0),
}


def get_preset(name: str) -> RenderPreset:
    """Look up a preset by name, with a clear error naming the choices."""
    try:
        return PRESETS[name]
    except KeyError:
        raise ValueError(
            f"unknown render preset {name!r}; choose one of {sorted(PRESETS)}"
        ) from None


class MultiViewRenderer:
    """Renders a fixed set of model cameras to uint8 RGB at one resolution.

    One instance owns one GL context: create one per worker process and close
    it (it is a context manager).  The model's offscreen buffer must be at
    least ``width x height`` (``configure_physics(spec, offscreen=...)``).
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        width: int,
        height: int,
        preset: RenderPreset | str = "fast",
        cameras: tuple[str, ...] = C.CAMERAS,
    ) -> None:
        preset = get_preset(preset) if isinstance(preset, str) else preset
        self._check_size(model, width, height)
        for cam in cameras:
            if mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, cam) < 0:
                raise ValueError(f"camera {cam!r} not in model (cameras: {self._cameras(model)})")
        self.model, self._scratch = model, mujoco.MjData(model)
        self.preset, self.cameras = preset, tuple(cameras)
        self.width, self.height = int(width), int(height)
        quality = model.vis.quality
        saved = (quality.shadowsize, quality.offsamples)
        quality.shadowsize = preset.shadow_size if preset.shadows else 0
        quality.offsamples = preset.msaa_samples
        try:
            self._renderer = mujoco.Renderer(model, self.height, self.width)
        finally:
            quality.shadowsize, quality.offsamples = saved
        flags = self._renderer.scene.flags
        flags[mujoco.mjtRndFlag.mjRND_SHADOW] = preset.shadows
        flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = preset.reflections
        self._option = mujoco.MjvOption()
        for group in (0, 1, 2):
            self._option.geomgroup[group] = 1
        for group in (3, 4, 5):
            self._option.geomgroup[group] = 0  # collision proxies and sites stay hidden
        self._option.sitegroup[:] = 0

    @staticmethod
    def _cameras(model: mujoco.MjModel) -> list[str]:
        return [model.camera(i).name for i in range(model.ncam)]

    @staticmethod
    def _check_size(model: mujoco.MjModel, width: int, height: int) -> None:
        if width < 1 or height < 1:
            raise ValueError(f"render size must be positive, got {width}x{height}")
        off = model.vis.global_
        if width > off.offwidth or height > off.offheight:
            raise ValueError(
                f"render size {width}x{height} exceeds the model's offscreen buffer "
                f"{off.offwidth}x{off.offheight}; compile with offscreen=({width}, {height})"
            )

    def synced(self, data: mujoco.MjData) -> mujoco.MjData:
        """The private scratch data at ``data``'s state: ``qpos`` (and mocap poses, time)
        copied, kinematics and camera poses recomputed; ``data`` itself is not touched."""
        scratch = self._scratch
        scratch.qpos[:] = data.qpos
        scratch.mocap_pos[:] = data.mocap_pos
        scratch.mocap_quat[:] = data.mocap_quat
        scratch.time = data.time
        mujoco.mj_kinematics(self.model, scratch)
        mujoco.mj_camlight(self.model, scratch)
        return scratch

    def render(self, data: mujoco.MjData) -> dict[str, np.ndarray]:
        """One (H, W, 3) uint8 image per camera, all from the state ``data.qpos``."""
        scratch = self.synced(data)
        images = {}
        for cam in self.cameras:
            self._renderer.update_scene(scratch, camera=cam, scene_option=self._option)
            images[cam] = self._renderer.render().copy()
        return images

    def close(self) -> None:
        self._renderer.close()

    def __enter__(self) -> MultiViewRenderer:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
