"""Tasks: skills, interaction goals, success predicates (paper, sections IV and VII).

* ``skills`` - :class:`SkillSpec` per local skill, unique language instructions,
  the cross-site :class:`MissionSpec` milestone lists;
* ``referring`` - referring expressions that identify one asset uniquely;
* ``goals`` - object-relative :class:`InteractionGoal` of a layout and skill;
* ``stepinfo`` / ``predicates`` / ``monitors`` - the per-step snapshot, the
  paper's physical success predicates and collision monitor, and their
  construction from a layout;
* ``contacts`` - MuJoCo -> ``StepInfo`` (the only module here importing MuJoCo);
* ``geometry`` - asset extents and frames read off a layout.

Nothing is imported eagerly, so the numpy-only modules stay MuJoCo-free.

From this project it imports only :mod:`pipeline.constants`, the records of
:mod:`pipeline.scene.layout` (``geometry`` also reads :mod:`pipeline.scene.assets`,
lazily) and, in ``contacts``, :mod:`pipeline.mj`.  It must not import planning, sim or
any package built on them, nor torch; and since the planners import ``skills``, ``goals``
and ``geometry``, every module but ``contacts`` must stay MuJoCo-free.
"""
