"""A compiled scene with its own data and depth + segmentation renderer, for the tests."""

from __future__ import annotations

import math

import numpy as np

from pipeline import constants as C
from pipeline.mj import mujoco
from pipeline.perception.estimate import ObjectEstimate
from pipeline.perception.observe import DepthNoise, DepthSegRenderer, observe
from pipeline.perception.truth import true_box
from pipeline.scene.randomiser import layout_for_seed
from pipeline.sim.synthesis import build_scene

W, H = 160, 120
NOISE = DepthNoise()


class Scene:
    """A compiled layout with its own data and renderer (closed by the fixture)."""

    def __init__(self, skill: str, seed: int, tmp) -> None:
        self.layout = layout_for_seed(skill, seed)
        self.compiled = build_scene(self.layout, tmp / f"{skill}_{seed}", offscreen=(W, H))
        self.model = self.compiled.model
        self.data = mujoco.MjData(self.model)
        self.compiled.reset(self.data)
        self.renderer = DepthSegRenderer(self.model, W, H)

    def observe(self, seed: int = 0, **kw) -> dict[str, ObjectEstimate]:
        rng = np.random.default_rng(seed)
        ests = observe(self.renderer, self.data, self.layout, self.data.time, NOISE, rng, **kw)
        return {e.instance: e for e in ests}

    def error(self, est: ObjectEstimate) -> tuple[float, float]:
        """(centre error in m, radius of the true box's circumscribed sphere)."""
        centre, half = true_box(self.model, self.data, self.compiled.body_ids[est.instance])
        return float(np.linalg.norm(np.asarray(est.centre) - centre)), float(np.linalg.norm(half))

    def move(self, instance: str, pos, quat=(1.0, 0.0, 0.0, 0.0)) -> None:
        adr = self.compiled.free_qpos_adr[instance]
        self.data.qpos[adr : adr + 7] = [*pos, *quat]
        mujoco.mj_forward(self.model, self.data)

    def place_uam(self, pos, yaw: float) -> None:
        adr = self.model.joint(C.BASE_JOINT).qposadr[0]
        self.data.qpos[adr : adr + 7] = [*pos, math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)]
        mujoco.mj_forward(self.model, self.data)
