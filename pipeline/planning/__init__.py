"""Trajectory optimisation for the UAM: MINCO and the generic planners built on it (numpy/scipy
only), the math that knows no scene, task or skill.

* :mod:`.minco` - minimum-control-effort piecewise polynomials (T-RO 2022), banded solve,
  energy, adjoint gradient propagation; :mod:`.poly` - evaluation and sampling.
* :mod:`.sampling`, :mod:`.penalties`, :mod:`.collision`, :mod:`.sdf` - sampled constraint
  penalties (kinematic, flatness, joints, corridor, whole-body clearance) with exact gradients.
* :mod:`.bounds` - named limits; :mod:`.timemap` - positive durations; :mod:`.optimize` -
  L-BFGS and the multi-trajectory problem; :mod:`.polytope`, :mod:`.corridor` - safe flight
  corridors and the transfer planner; :mod:`.feasibility` - the dense pre-commit check;
  :mod:`.ik` - the arm's rest poses by inverse kinematics.

The whole-body expert of the local skills, which knows scenes and tasks, is
:mod:`pipeline.expert`, built on this package.  From this project it imports only
:mod:`pipeline.constants` and the numpy modules of :mod:`pipeline.robot`.  It must not
import scene, tasks, expert, sim, runtime, scenegraph or any other package that executes or
learns from its plans, and nothing here imports mujoco or torch (a test checks it).  scipy
is imported eagerly; numba only by the compiled kernels (``_minco_jit``, ``_penalty_jit``,
``_fused_jit``, ``fused``), which are loaded on first use (``UAM_NO_JIT=1``: numpy only).
"""
