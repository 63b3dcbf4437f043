"""The deployable runtime bundle: policy checkpoint, runtime config, scene graphs, manifest.

:mod:`.core` builds, tars, loads and verifies a bundle (``build_bundle``, ``load_bundle``,
``Bundle``); :mod:`.manifest` its file digests and package versions; :mod:`.tar` the
deterministic tar; :mod:`.sign` Ed25519 signatures of the manifest.

It reads a checkpoint only through :mod:`pipeline.policy.registry` and the file names that
module names; the caller says which commit built it.  It must not import episode,
scenegraph, eval or :mod:`pipeline.cli`.
"""
