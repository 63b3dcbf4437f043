"""Policies: the one chunk-policy interface, its processor, and the policy types behind a
registry.

``base`` (:class:`~pipeline.policy.base.ChunkPolicy`: loss, ``sample_chunk``, the RTC
``sample_chunk_with_prefix``, save/load), ``processor`` (quantile normalisation with the
dataset's statistics, decoding to world targets), ``registry`` (policy types by name,
``load_policy``), ``settings`` (the Hydra ``policy`` group -> a policy's config), and the
two types, :mod:`~pipeline.policy.compact` and :mod:`~pipeline.policy.pi05`.

From this project it imports only :mod:`pipeline.constants`,
:mod:`pipeline.data.encoding` (``processor``) and :mod:`pipeline.infra.atomic`; it must
not import train, runtime, sim, scene, robot or any other pipeline package, nor mujoco.
torch is imported eagerly by ``base`` and ``processor``.  This ``__init__`` must import
nothing, and ``registry`` imports a type's module only when that type is used, so that
loading the interface loads no backbone (transformers, peft) and no lerobot.
"""
