"""Simulation: the MuJoCo episode loop, the expert's execution, rendering, and the rollout
shards of the plan and render stages.

``runner`` steps physics, the whole-body controller, the task's success predicate and the
collision monitor on the simulated ``clock``; ``episode`` wires it to a compiled task
scene; ``scripted`` gives min-jerk keyframe references; ``expert`` executes a whole-body
plan and classifies the rollout kept or rejected, ``synthesis`` runs seed -> layout ->
plan -> rollout and saves the kept rollouts; ``render`` is the synchronized base and wrist
camera renderer.  ``rollouts`` (the plan stage) and ``replay`` (the render stage) build
their stages' shards.  ``onboard`` reads the robot's own signals (finger encoders, pad touch
readings, measured state) that failure detection may use; ``faults`` injects failures (an
object removed on the clock) to test it.

From this project it imports robot, scene, tasks, planning, :mod:`pipeline.mj`,
:mod:`pipeline.infra` and, in ``replay``, the ``windows`` and ``frames`` modules of
:mod:`pipeline.data`.  It must not import what runs or learns on top of it (policy, train,
runtime, scenegraph, eval, aggregate), nor torch or lerobot.
"""
