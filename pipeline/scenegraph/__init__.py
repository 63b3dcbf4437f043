"""The Scene Graph of paper Sec. VI: model, free space, builder and relational resolver.

* :mod:`~pipeline.scenegraph.model` (+ :mod:`~pipeline.scenegraph.nodes`): the
  records - Areas, convex free-space Cells and their Portals, object and
  furniture Nodes, relation edges - and :mod:`~pipeline.scenegraph.codec`,
  their versioned JSON.
* :mod:`~pipeline.scenegraph.freespace`: the clearance-eroded convex
  decomposition of a layout's flyable volume; :mod:`~pipeline.scenegraph.areas`:
  the semantic areas a partition separates.
* :mod:`~pipeline.scenegraph.relations`: geometric spatial relations.
* :mod:`~pipeline.scenegraph.builder`: ``build_scene_graph(layout)`` and
  ``from_stage(path)``.
* :mod:`~pipeline.scenegraph.resolver`: ``Query``, ``resolve`` and
  ``resolve_unique`` (Sec. VI-B's |C(Q)| = 1).

Beside the graph it holds the missions of Sec. VI: interaction regions and routing,
mission plans and their rule and LLM composers, the mission scenes of the missions stage,
the executor of Algorithm 1 with its transfer and outcome records, the whole-task
demonstrations of the monolithic baseline, and one standalone mission
(``standalone_mission``, what ``uam-run-mission`` runs).  It builds on scene, tasks,
planning, robot, sim and runtime, and must not import eval or aggregate, which run it (nor
:mod:`pipeline.cli`, which runs it from the command line); a trained policy reaches it
only through the runtime (``bundle``, ``policy_source``), never from
:mod:`pipeline.policy` or :mod:`pipeline.train` directly.  This ``__init__`` loads the
graph modules above, and with them numpy, scipy, planning, scene and tasks, but neither
MuJoCo nor torch; the mission modules, which run MuJoCo, are not imported here.
"""

from pipeline.scenegraph.builder import build_scene_graph, from_stage
from pipeline.scenegraph.codec import SceneGraphFormatError
from pipeline.scenegraph.freespace import FreeSpaceSettings
from pipeline.scenegraph.model import RelationSettings, SceneGraph, Viewer
from pipeline.scenegraph.resolver import (
    GroundingError,
    Query,
    QueryError,
    resolve,
    resolve_unique,
)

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
