"""The mission executor's test world: one water_plant mission scene, compiled once."""

from __future__ import annotations

from types import SimpleNamespace

from pipeline.config.compose import load_config
from pipeline.runtime.settings import runtime_settings
from pipeline.scene.compiler import compile_stage
from pipeline.scene.stage import write_stage
from pipeline.scenegraph.graph.builder import build_scene_graph
from pipeline.scenegraph.language.composer import RuleComposer
from pipeline.scenegraph.mission import mission_executor as X
from pipeline.scenegraph.mission.mission_scene import mission_layout, receptacle_ids
from pipeline.scenegraph.mission.oracle_skills import OracleSkills
from pipeline.tasks.referring import NOUNS

MISSION, SEED = "water_plant", 0


def executor(world, **settings):
    """The oracle-skilled executor of ``world`` with ``ExecutorSettings(**settings)``."""
    w = world
    return X.MissionExecutor(
        w.scene, w.graph, w.runtime, OracleSkills(w.runtime), X.ExecutorSettings(**settings)
    )


def make_world(folder):
    """The scene (compiled in ``folder``), graph, plan, expected instances and runtime."""
    layout = mission_layout(MISSION, SEED)
    scene = compile_stage(write_stage(layout, folder))
    graph = build_scene_graph(layout)
    target = layout.asset(layout.target_id)
    text = f"water the plant with the {target.color} {NOUNS[target.category]}"
    plan = RuleComposer().compose(text, graph)
    expected = {target.category: target.instance_id, **receptacle_ids(layout)}
    runtime = runtime_settings(load_config([]).runtime)
    return SimpleNamespace(
        layout=layout, scene=scene, graph=graph, plan=plan, expected=expected, runtime=runtime
    )
