"""The runtime: asynchronous chunk realization (MPAR and its baselines), policy serving, the
deployable bundle and the closed-loop episode, one subpackage each.

* :mod:`~pipeline.runtime.realization` (paper, Sec. V; ``docs/architecture.md``, "The
  runtime"): ``path``, ``mpar``, ``realize`` (+ ``_tracking_jit``), ``clearance``,
  ``envelope``, ``trajectory`` and ``rtc_direct``;
* :mod:`~pipeline.runtime.serving`: ``protocol`` (OpenPI's msgpack-numpy wire format),
  ``client``, ``server``, ``inference``, ``lerobot_stock`` and ``serving`` (what a server
  serves: a bundle's policy for ``uam-serve``, or a bare checkpoint folder);
* :mod:`~pipeline.runtime.bundle`: ``core``, ``manifest``, ``tar`` and ``sign``;
* :mod:`~pipeline.runtime.episode`: ``loop`` (the asynchronous episode), ``latency``,
  ``sources``, ``policy_source``, ``metrics``, ``local`` and ``skill`` (one local-skill
  episode; ``uam-run-skill``);
* ``settings``: the runtime's objects from the ``runtime`` config group.

The command lines are :mod:`pipeline.cli`'s.  It builds on planning, expert, sim, data,
robot, scene, tasks, :mod:`pipeline.config` (the ``runtime`` group's records in
:mod:`~pipeline.config.runtime_schema` are the components' own; ``settings`` validates a
bundle's ``runtime.json`` with them) and :mod:`pipeline.policy`
(the interface in ``inference``, the registry lazily; ``sources`` also reads the compact
policy's RTC weights, lazily), and must not import the packages built on it: scenegraph,
baseline, eval, aggregate and :mod:`pipeline.cli`.  ``serving.protocol`` and
``serving.client`` must load neither torch, mujoco, lerobot, :mod:`pipeline.policy` nor
:mod:`pipeline.data` (a test checks).  torch is imported eagerly only by ``inference`` and
``lerobot_stock``, lerobot lazily in ``lerobot_stock``, :mod:`pipeline.train` only lazily
(``bundle`` leaves a checkpoint's training-only files out) and mlflow only through
:mod:`pipeline.infra.tracking`, lazily.
"""

# The library code a closed-loop episode runs (the runtime and what it builds on, the
# policies included): the stages' dvc.yaml deps and the trials' shard fingerprints list it
RUNTIME_CODE = (
    "pipeline/runtime",
    "pipeline/sim",
    "pipeline/planning",
    "pipeline/expert",
    "pipeline/tasks",
    "pipeline/scene",
    "pipeline/robot",
    "pipeline/policy",
    "pipeline/data",
)
