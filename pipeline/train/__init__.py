"""Training: the fine-tuning loop, its data, frozen features, checkpoints and offline
evaluation (the features and train stages).

``settings`` (what a checkpoint keeps of the ``train`` group's recipe), ``schedule`` (warm-up +
cosine), ``data`` (episode split, frame cache, seeded resumable sampler, frozen-feature
hook), ``features`` (the features stage: frozen vision features on disk, read by row),
``loop`` (AdamW, clipping, accelerate, bf16 on CUDA), ``checkpoint`` (safetensors + JSON,
exact resume), ``offline_eval`` (held-out error of decoded chunks), ``plots`` (the loss
plot), ``layout`` (the run folder's names, without torch) and ``stage`` (the train stage).

From this project it imports only :mod:`pipeline.constants`, :mod:`pipeline.config` (the
``train`` group's ``TrainConfig`` is the recipe), :mod:`pipeline.data`,
:mod:`pipeline.infra.atomic` and :mod:`pipeline.policy` (the interface, processor,
settings and registry, never a policy type's module).  It must not import sim, runtime,
scene, robot or any other simulation code, nor mujoco.  torch is imported eagerly,
accelerate (``loop``) and lerobot (``data``'s loader) lazily.
"""
