"""Closed-loop data aggregation, DAgger-style (the aggregate stage).

``relabel`` (the expert's chunk from a visited state), ``rollouts`` (the policy through
the runtime as evaluated), ``dataset`` (the previous dataset plus the relabelled
rollouts, written with LeRobot's API, the union's stats exact) and ``stage`` (the rounds).

It builds on runtime, sim, planning, data, train and the policy registry (with scene,
tasks and robot); it must not import eval or scenegraph.  torch loads eagerly through
``train.stage``; lerobot lazily in ``dataset``.
"""
