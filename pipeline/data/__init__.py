"""Dataset code: the paper's 8-D encoding, training windows, render shards, exact
statistics, the LeRobot export and publishing.

``encoding`` (z_t and chunk encode/decode, pure numpy), ``windows`` (the 0.25 s windows of
a kept rollout), ``frames`` (the render stage's shard: the windows plus a base and a wrist
image per window, validated on read), ``stats`` (exact quantiles in LeRobot's
``stats.json`` schema), ``lerobot_export`` (the export stage, with LeRobot's own writer),
``lerobot_read`` (opening an exported dataset, its columns, frames and flat chunk) and
``publish`` (local copy, Hugging Face ``datasets`` table, Hub push).

From this project it imports only :mod:`pipeline.constants` and :mod:`pipeline.infra`; it
must import no other pipeline package, since sim, policy, train, runtime and aggregate
import it.  It must not import torch or mujoco: lerobot (which brings torch) is imported
inside ``lerobot_export``'s and ``lerobot_read``'s functions, and ``publish`` loads ``datasets`` and
``huggingface_hub`` the same way.
"""
