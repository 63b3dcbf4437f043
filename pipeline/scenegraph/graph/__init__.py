"""The Scene Graph itself (paper, Sec. VI-A): its records, their JSON codec and the builder.

:mod:`.model` (+ :mod:`.nodes`) holds the records - Areas, convex free-space Cells and
their Portals, object and furniture Nodes, relation edges; :mod:`.relations` the geometric
spatial relations; :mod:`.areas` the semantic areas a partition separates; :mod:`.codec`
their versioned JSON; :mod:`.builder` ``build_scene_graph(layout)`` and ``from_stage(path)``.

It builds on scene, tasks, planning and robot and on
:mod:`pipeline.scenegraph.navigation.freespace` (the cells); it must not import the
language or mission subpackages, MuJoCo or torch.
"""
