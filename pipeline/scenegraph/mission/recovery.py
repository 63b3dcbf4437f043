"""Re-observe and re-ground after a detected local failure (beyond the paper, Sec. VIII).

The paper's executor goes on after a failed skill.  With ``runtime.recovery`` (the
evaluation's ``full+recovery`` variant) the mission executor instead, on a failure its
onboard monitor detected (:mod:`pipeline.runtime.episode.detect`): flies back to a free
cell (a ``retreat``), looks again (:func:`reobserve`: both cameras' depth and
segmentation from the robot's state, :mod:`pipeline.perception`, then the online graph
update :func:`~pipeline.scenegraph.graph.update.update_graph`), re-grounds the skill's
target on the updated graph (:func:`lost_target` says when it cannot: the object is not
seen where it should be, or has left its support), flies to a new handoff chosen and
verified on the updated graph, and runs the skill again, up to ``max_attempts`` tries.
A skill that starts holding an object is not retried after a drop (the object must be
picked up again: a new mission step, not a retry).

Only what the robot measures drives this: the detections, its state, its cameras.
The simulator's predicates still decide success, and a retry is counted as one.
"""

from __future__ import annotations

import numpy as np

from pipeline.config.runtime_schema import RecoveryConfig
from pipeline.perception.expect import expected_in_view
from pipeline.perception.observe import DepthNoise, DepthSegRenderer, observe
from pipeline.runtime.episode.detect import DROPPED_PAYLOAD
from pipeline.scene.layout import SceneLayout
from pipeline.scenegraph.graph.model import SceneGraph
from pipeline.scenegraph.graph.update import UpdateSettings, update_graph

NOISE = DepthNoise()


def view_size(model, cfg: RecoveryConfig) -> tuple[int, int]:
    """(width, height) of the re-observation: the config's, within the model's offscreen
    buffer (a policy's scene is compiled with a buffer of its own image size)."""
    vis = model.vis.global_
    return min(cfg.image_width, int(vis.offwidth)), min(cfg.image_height, int(vis.offheight))


def reobserve(
    graph: SceneGraph,
    model,
    data,
    layout: SceneLayout,
    t: float,
    cfg: RecoveryConfig,
    rng,
    *,
    held: str | None = None,
) -> SceneGraph:
    """The graph after one look from the robot's state in ``data`` (module doc).

    Objects move only on estimates from views that show them whole (partial views are
    biased toward the part in sight); an object seen at all, whole or in part, is not
    marked unseen.  ``held``: the object the executor holds (the gripper carries it; the
    graph built before the mission does not know).
    """
    w, h = view_size(model, cfg)
    with DepthSegRenderer(model, w, h) as renderer:
        views = renderer.views(data)
        whole = observe(renderer, data, layout, t, NOISE, rng, partial=False, views=views)
        seen = observe(renderer, data, layout, t, NOISE, rng, views=views)
    whole = [e for e in whole if e.instance != held]
    believed = {
        n.id: (n.centre, float(np.linalg.norm(n.box.half)))
        for n in graph.objects
        if not n.held and n.id != held
    }
    expected = expected_in_view(views.values(), believed) - {e.instance for e in seen}
    settings = UpdateSettings(cfg.move_threshold)
    return update_graph(graph, whole, t=t, expected=expected, settings=settings)


def lost_target(graph: SceneGraph, target: str, held: str | None = None) -> str | None:
    """Why ``target`` cannot be retried on the updated graph, or None (``held``: the object
    in the gripper, which is where the executor put it)."""
    node = graph.node(target)
    if target == held:
        return None
    if node.unseen:
        return f"{target} is not where the graph had it and was not seen elsewhere"
    if not node.held and node.support is None:
        return f"{target} has left its support"
    return None


def retry_blocked(detections, starts_holding: bool) -> str | None:
    """Why a failed attempt is not retried, or None (module doc)."""
    if not detections:
        return "no failure detected onboard"
    if starts_holding and any(d.kind == DROPPED_PAYLOAD for d in detections):
        return "the held object was dropped"
    return None
