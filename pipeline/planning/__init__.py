"""Trajectory optimisation for the UAM: MINCO and the planners built on it (numpy/scipy only).

* :mod:`.minco` - minimum-control-effort piecewise polynomials (T-RO 2022), banded solve,
  energy, adjoint gradient propagation; :mod:`.poly` - evaluation and sampling.
* :mod:`.sampling`, :mod:`.penalties`, :mod:`.collision`, :mod:`.sdf` - sampled constraint
  penalties (kinematic, flatness, joints, corridor, whole-body clearance) with exact gradients.
* :mod:`.bounds` - named limits; :mod:`.timemap` - positive durations; :mod:`.optimize` -
  L-BFGS and the multi-trajectory problem; :mod:`.polytope`, :mod:`.corridor` - safe flight
  corridors and the transfer planner; :mod:`.feasibility` - the dense pre-commit check.
* :mod:`.wholebody` - the whole-body expert planner of the local skills, built from
  :mod:`.ik` (rest poses), :mod:`.obstacles` (scene boxes, robot/held spheres, collision
  groups), :mod:`.phases` (one joint base/yaw/arm MINCO problem per phase),
  :mod:`.skillphases` and :mod:`.sequences` (the phases of each skill).

From this project it imports only :mod:`pipeline.constants`, the numpy modules of
:mod:`pipeline.robot`, the records of :mod:`pipeline.scene.layout` and the MuJoCo-free
modules of :mod:`pipeline.tasks` (``geometry``, ``goals``, ``skills``).  It must not
import sim, runtime, scenegraph or any other package that executes or learns from its
plans, and nothing here imports mujoco or torch (a test checks it).  scipy is imported
eagerly; numba only by the compiled kernels (``_minco_jit``, ``_penalty_jit``,
``_fused_jit``, ``fused``), which are loaded on first use (``UAM_NO_JIT=1``: numpy only).
"""
