"""The Scene Graph of paper Sec. VI and the missions built on it, in four subpackages.

* :mod:`~pipeline.scenegraph.graph`: the records (Areas, convex free-space Cells and their
  Portals, object and furniture Nodes, relation edges), the geometric relations, the
  versioned JSON codec and the builder (``build_scene_graph(layout)``, ``from_stage(path)``);
* :mod:`~pipeline.scenegraph.navigation`: the clearance-eroded free space, interaction
  regions, routing and the transfer between sites;
* :mod:`~pipeline.scenegraph.language`: the relational resolver (``Query``, ``resolve``,
  ``resolve_unique``: Sec. VI-B's |C(Q)| = 1), mission plans and their rule and LLM
  composers;
* :mod:`~pipeline.scenegraph.mission`: the executor of Algorithm 1, its outcome records,
  the mission scenes of the missions stage and one standalone mission (what
  ``uam-run-mission`` runs).

It builds on scene, tasks, planning, expert, robot, sim and runtime, and must not import
eval, aggregate or baseline, which run it (nor :mod:`pipeline.cli`, which runs it from the
command line); a trained policy reaches it only through the runtime (``bundle``,
``policy_source``), never from :mod:`pipeline.policy` or :mod:`pipeline.train` directly.
This ``__init__`` loads the graph modules, and with them numpy, scipy, planning, scene and
tasks, but neither MuJoCo nor torch; the mission modules, which run MuJoCo, are not
imported here.
"""

from pipeline.scenegraph.graph.builder import build_scene_graph, from_stage
from pipeline.scenegraph.graph.codec import SceneGraphFormatError
from pipeline.scenegraph.graph.model import RelationSettings, SceneGraph, Viewer
from pipeline.scenegraph.language.resolver import (
    GroundingError,
    Query,
    QueryError,
    resolve,
    resolve_unique,
)
from pipeline.scenegraph.navigation.freespace import FreeSpaceSettings

__all__ = [
    "FreeSpaceSettings",
    "GroundingError",
    "Query",
    "QueryError",
    "RelationSettings",
    "SceneGraph",
    "SceneGraphFormatError",
    "Viewer",
    "build_scene_graph",
    "from_stage",
    "resolve",
    "resolve_unique",
]
