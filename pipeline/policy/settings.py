"""The Hydra ``policy`` group -> the config mapping of the chosen policy type.

One typed group (:class:`pipeline.config.schema.PolicyConfig`) serves both policies;
this picks the keys each one reads, so ``registry.make_policy(name, kwargs, processor)``
builds it.  A ``pi05`` with ``pretrained: null`` is the tiny random configuration of the
same classes (tests, CPU), never a silent stand-in for the real checkpoint.
"""

from __future__ import annotations


def policy_kwargs(policy_cfg) -> tuple[str, dict]:
    """(policy_type, config mapping) for ``registry.make_policy``."""
    p = policy_cfg
    if p.name == "compact":
        return "compact", {
            "lora_rank": p.lora_rank_language,
            "d_model": p.d_model,
            "expert_layers": p.expert_layers,
            "expert_heads": p.expert_heads,
            "context_layers": p.context_layers,
            "flow_steps": p.flow_steps,
            "velocity_dropout": p.velocity_dropout,
            "vision_grid": p.vision_grid,
            "vision_layer": p.vision_layer,
            "sample_noise_scale": p.sample_noise_scale,
            "keypoints": p.keypoints,
        }
    if p.name == "pi05":
        kwargs = {
            "lora_rank_language": p.lora_rank_language,
            "lora_rank_action_expert": p.lora_rank_action_expert,
            "num_inference_steps": p.flow_steps,
            "dtype": p.dtype,
            "gradient_checkpointing": p.gradient_checkpointing,
        }
        if p.pretrained is None:
            kwargs["tiny"] = {}
        else:
            kwargs["pretrained"] = p.pretrained
        return "pi05", kwargs
    raise ValueError(f"policy.name: unknown policy {p.name!r} (choices: compact, pi05)")
