"""One asynchronous closed-loop episode (paper, Sec. V and VII-C).

:mod:`.loop` runs the episode: chunks requested from a source while the committed
trajectory is tracked, each new chunk realized at its handoff; :mod:`.latency` the
inference-latency conditions C0-C3; :mod:`.sources` the oracle chunk source and
:mod:`.policy_source` a policy client's; :mod:`.metrics` the episode's figures;
:mod:`.local` one local-skill episode in a compiled scene and :mod:`.skill` what
``uam-run-skill`` runs; :mod:`.detect` and :mod:`.detectors` the failure monitor fed the
onboard signals of every step (its detections are recorded, success stays the predicates').

It builds on realization, serving's client, sim, tasks and scene; it must not import
scenegraph, eval, aggregate or :mod:`pipeline.cli`.
"""
