"""Evaluation: the paper's closed-loop trials, their tables and the report (the evaluate
stage).

``local_skills`` (paired local-skill trials under C0-C3 as shards, with ``diagnostic``'s
policy-against-expert comparison), ``missions`` (cross-site mission trials) and
``monolithic`` (the whole-task VLA baseline), the kinds of trial of ``trial_kind`` that
``evaluate`` runs together; ``stats``,
``tables`` and ``mission_tables`` compute Tables I-IV, ``report``, ``mission_report`` and
``aggregation_report`` write ``report.md``, and ``video`` renders rollout videos.

It sits on top: it runs trials through runtime, scenegraph and sim (with scene, tasks,
planning, robot and :mod:`pipeline.policy.registry`), and it must not import aggregate
(whose ``rounds.json`` it reads as a file) or train.  All of those imports, and torch,
MuJoCo, PyAV and matplotlib, are made inside the functions that run or draw, so importing
an eval module loads only numpy, :mod:`pipeline.constants` and :mod:`pipeline.infra`.
"""
