"""Missions across sites (paper, Sec. VI-D, Algorithm 1): the mission executor and what
surrounds one mission run.

:mod:`.mission_executor` executes a plan milestone by milestone (grounding, route,
transfer, handoff, local skill, recover) with the oracle's or a policy's local skills;
:mod:`.outcome` its per-stage records and the mission result (Table IV);
:mod:`.mission_scene` the cross-site mission scenes and :mod:`.mission_set` the missions
stage's output; :mod:`.run` prepares, composes and runs one mission and writes its outputs;
:mod:`.standalone_mission` is what ``uam-run-mission`` runs.

It builds on the other scenegraph subpackages, sim, runtime, scene, tasks and planning, and
renders plots only through :mod:`pipeline.eval.mission_plot` (lazily); it must not import
aggregate, train or :mod:`pipeline.cli`.
"""
