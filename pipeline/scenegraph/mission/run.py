"""One cross-site mission: its scene, instruction, plan, execution and written outputs.

The mission scene of ``(mission, seed)`` (:mod:`.mission_scene`) is written as a USD stage
and compiled, its Scene Graph built from the layout (:func:`prepare`), the instruction drawn
from the family's phrasings naming the object by colour (:func:`mission_instruction`),
composed into a plan (:func:`compose`: rules, or the fixed YAML plan of the family) and
executed (:func:`run_mission`, :class:`~.mission_executor.MissionExecutor`) with the expert oracle
or a trained policy (:class:`PolicySkills`) for the local skills.  Used by
``uam-run-mission`` (:mod:`.standalone_mission`), the whole-task rollouts
(:mod:`~pipeline.baseline.whole_task`) and the mission evaluation (:mod:`pipeline.eval.missions`,
:mod:`pipeline.eval.monolithic`).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pipeline import constants as C
from pipeline.infra.atomic import write_json
from pipeline.runtime.episode.policy_source import PolicySource
from pipeline.runtime.settings import runtime_settings
from pipeline.scenegraph.graph.builder import build_scene_graph
from pipeline.scenegraph.graph.codec import save as save_graph
from pipeline.scenegraph.language.composer import FixedPlanComposer, RuleComposer
from pipeline.tasks.referring import NOUNS

MISSION_TEXT_STREAM = 0x3E55  # seed stream of the mission instruction, beside the mission seed

# phrasings the rule composer understands ({obj}: the object by colour; receptacles by noun)
PHRASINGS = {
    "water_plant": ("water the plant with {obj}", "pour water from {obj} into the flower pot",
                    "use {obj} to water the plant"),
    "water_then_discard": ("water the plant with {obj}, then throw it away",
                           "use {obj} to water the plant and discard it in the trash bin "
                           "afterwards"),
    "discard_empty_bottle": ("throw {obj} into the trash bin", "discard {obj}",
                             "get rid of {obj}"),
    "store_rect_block": ("put {obj} into the storage box", "store {obj}"),
    "store_fan_block": ("put {obj} into the storage box", "store {obj}"),
}  # fmt: skip
if set(PHRASINGS) != set(C.MISSIONS):  # pragma: no cover - a data contract
    raise RuntimeError("PHRASINGS must cover constants.MISSIONS")


def mission_instruction(layout, rng: np.random.Generator) -> str:
    """One of the family's phrasings, naming the object as ``the <colour> <noun>``."""
    target = layout.asset(layout.target_id)
    options = PHRASINGS[layout.task]
    text = options[int(rng.integers(len(options)))]
    return text.format(obj=f"the {target.color} {NOUNS[target.category]}")


@dataclass
class MissionScene:
    """A compiled mission scene, its graph and the evaluator's truth."""

    layout: object
    scene: object
    graph: object
    expected: dict[str, str]  # category -> the instance the mission means


def prepare(
    mission: str,
    seed: int,
    workdir: str | Path,
    graph=None,
    offscreen=(640, 480),
    unique: bool = False,
) -> MissionScene:
    """Write, compile and graph the mission scene of ``(mission, seed)`` under ``workdir``."""
    from pipeline.scenegraph.mission.mission_scene import (  # lazy: loads mujoco, pxr, trimesh
        mission_layout,
        receptacle_ids,
    )
    from pipeline.sim.synthesis import build_scene  # lazy: loads mujoco, pxr, trimesh

    layout = mission_layout(mission, seed, unique=unique)
    scene = build_scene(layout, Path(workdir), offscreen=offscreen)
    graph = build_scene_graph(layout) if graph is None else graph
    target = layout.asset(layout.target_id)
    expected = {target.category: target.instance_id, **receptacle_ids(layout)}
    return MissionScene(layout, scene, graph, expected)


def compose(ms: MissionScene, instruction: str, composer: str = "rules"):
    """The mission plan of ``instruction``: composed by the rules, or the family's fixed plan
    (YAML) narrowed by the instruction's references so that it grounds on this scene."""
    if composer == "fixed":
        return FixedPlanComposer().compose(instruction, ms.graph)
    return RuleComposer().compose(instruction, ms.graph)


def run_mission(ms: MissionScene, plan, runtime, skills, seed: int, **settings):
    """Execute ``plan`` on the prepared scene; ``settings`` go to ExecutorSettings."""
    from pipeline.scenegraph.mission.mission_executor import (  # lazy: loads mujoco, pxr, trimesh
        ExecutorSettings,
        MissionExecutor,
    )

    ex = MissionExecutor(ms.scene, ms.graph, runtime, skills, ExecutorSettings(**settings))
    return ex.run(plan, seed, ms.expected)


class PolicySkills:
    """Chunk sources from a trained policy client (the same one for every skill)."""

    def __init__(self, client, renderer, seed: int, timeout: float) -> None:
        self.client, self.renderer, self.seed, self.timeout = client, renderer, seed, timeout

    def __call__(self, layout, instruction: str, t0: float, rng):

        return PolicySource(self.client, seed=self.seed), self.timeout


def mission_runtime(bundle, runtime=None):
    """The runtime settings of ``bundle``'s ``runtime.json`` or, without a bundle, of
    ``runtime`` (the caller's ``runtime`` config group: the library loads no config)."""
    if bundle is not None:
        return runtime_settings(bundle.runtime)
    if runtime is None:
        raise ValueError("a mission without a bundle needs the runtime config group (runtime=)")
    return runtime_settings(runtime)


def write_mission_outputs(out: Path, ms: MissionScene, plan, res) -> None:
    """``scene_graph.json``, ``plan.json`` and ``result.json`` in ``out`` (the plot of the run,
    :func:`pipeline.eval.mission_plot.plot_mission`, is the caller's: evaluation draws it)."""
    save_graph(ms.graph, out / "scene_graph.json")
    write_json(out / "plan.json", plan.to_json())
    write_json(out / "result.json", res.to_json())
