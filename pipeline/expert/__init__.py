"""The whole-body expert planner of the local skills (paper, Sec. IV): the supervision's plans.

* :mod:`.wholebody` - ``plan_skill(layout, skill)``, the whole-body plan of one local skill;
* :mod:`.sequences` and :mod:`.skillphases` - the phases of each skill, their rest poses
  (by :mod:`pipeline.planning.ik`), collision groups and grip events;
* :mod:`.phases` - one joint base/yaw/arm MINCO problem per phase;
* :mod:`.obstacles` - the scene boxes, robot and held-object spheres and the grouped
  whole-body collision penalty.

It builds on :mod:`pipeline.planning` (the trajectory math), :mod:`pipeline.robot`, the
records of :mod:`pipeline.scene.layout` and the MuJoCo-free modules of
:mod:`pipeline.tasks` (``geometry``, ``goals``, ``skills``).  It must not import sim,
runtime, scenegraph or any other package that executes or learns from its plans, nor
mujoco or torch (a test checks it).
"""
