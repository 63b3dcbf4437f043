"""Shared fixtures: generated scenes (several skills and seeds) and their graphs, built once."""

from __future__ import annotations

import pytest

from pipeline.scene.randomiser import layout_for_seed
from pipeline.scenegraph.graph.builder import build_scene_graph

# (task, seed): every skill once, the held-object tasks at both sites
SCENES = (
    ("grasp_bottle", 1),
    ("grasp_rect_block", 2),
    ("grasp_fan_block", 7),
    ("water_plant", 0),
    ("store_block", 3),
    ("discard_bottle", 5),
    ("grasp_bottle", 7),  # its doorway is left out by coverage alone: the bridging pass adds it
)


@pytest.fixture(scope="session")
def scenes():
    """(task, seed) -> (layout, scene graph)."""
    out = {}
    for task, seed in SCENES:
        layout = layout_for_seed(task, seed)
        out[(task, seed)] = (layout, build_scene_graph(layout))
    return out


@pytest.fixture(params=SCENES, ids=[f"{t}-{s}" for t, s in SCENES])
def scene(request, scenes):
    """One (layout, graph) pair per generated scene."""
    return scenes[request.param]
