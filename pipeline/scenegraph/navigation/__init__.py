"""Navigation over the Scene Graph (paper, Sec. VI-C): free space, interaction regions,
routes and the transfer between sites.

:mod:`.freespace` decomposes a layout's flyable volume into clearance-eroded convex cells;
:mod:`.regions` builds a skill's feasible interaction region and its handoff candidates
(:mod:`.approach`: the approach boxes); :mod:`.routing` searches the cell graph for a route
to a region; :mod:`.transfer` plans and checks the corridor MINCO of a Navigate.

It builds on :mod:`pipeline.scenegraph.graph`, planning, expert, scene and robot; it must
not import the language or mission subpackages, MuJoCo or torch.
"""
