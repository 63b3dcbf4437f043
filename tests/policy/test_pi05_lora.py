"""The pi05 LoRA recipe and configuration: ranks per module group, what trains, round trips.

Builds the tiny random PI05 (same LeRobot classes, small dims) on the CPU; see
``pipeline/policy/pi05/lora.py`` for the module-name patterns under test.
"""

from __future__ import annotations

import json
import re

import pytest
import torch

pytest.importorskip("lerobot.policies.pi05")

from pipeline.policy.pi05 import (
    Pi05ChunkConfig,
    PI05ChunkPolicy,
    TinyDims,
    lora_rank_report,
    parameter_report,
)
from pipeline.policy.pi05 import lora as L
from pipeline.policy.pi05.modeling_pi05 import rtc_prefix_weights
from tests.policy.compact_support import single_thread  # noqa: F401 (a fixture)

PROJ_PER_LAYER = 7  # q, k, v, o, gate, up, down


# Tiny matrices: intra-op threads only add contention (5x slower on a loaded 2-core box).
pytestmark = pytest.mark.usefixtures("single_thread")


@pytest.fixture(scope="module")
def policy() -> PI05ChunkPolicy:
    return PI05ChunkPolicy(Pi05ChunkConfig.tiny_test())


def test_ranks_per_group(policy):
    depth = policy.config.tiny.depth
    assert lora_rank_report(policy.model) == {
        "language_model": {16: PROJ_PER_LAYER * depth},
        "action_expert": {32: PROJ_PER_LAYER * depth},
    }
    # OpenPI's alpha == rank: every adapter scales by exactly 1
    scalings = {m.scaling["default"] for m in policy.model.modules() if hasattr(m, "lora_A")}
    assert scalings == {1.0}


def test_only_lora_and_projections_train(policy):
    named = dict(policy.inner.named_parameters())
    trainable = {n for n, p in named.items() if p.requires_grad}
    lora = {n for n in named if re.fullmatch(L.LORA_PARAM_RE, n)}
    proj = {n for n in named if re.fullmatch(L.PROJECTION_RE, n)}
    assert proj == {
        f"model.{m}.{w}"
        for m in ("action_in_proj", "action_out_proj", "time_mlp_in", "time_mlp_out")
        for w in ("weight", "bias")
    }
    assert trainable == lora | proj
    frozen_groups = ("vision_tower", "multi_modal_projector", "embed_tokens", "layernorm", "norm")
    for n, p in named.items():
        if any(g in n for g in frozen_groups) and "lora_" not in n:
            assert not p.requires_grad, n
    report = parameter_report(policy.inner)
    assert report["trainable"] == report["lora"] + sum(named[n].numel() for n in proj)
    assert report["lora"] == sum(named[n].numel() for n in lora)


def test_patterns_on_real_module_names():
    """The anchored patterns on the full-size names (18 layers), with and without PEFT's prefix."""
    pg = "model.paligemma_with_expert.paligemma.model."
    ex = "model.paligemma_with_expert.gemma_expert.model."
    for prefix in ("", "base_model.model."):
        assert L.module_group(prefix + pg + "language_model.layers.17.mlp.down_proj") == (
            "language_model"
        )
        assert L.module_group(prefix + ex + "layers.0.self_attn.o_proj") == "action_expert"
        for name in (
            pg + "vision_tower.vision_model.encoder.layers.3.self_attn.q_proj",
            pg + "multi_modal_projector.linear",
            pg + "language_model.embed_tokens",
            ex + "layers.2.input_layernorm.dense",
            "model.action_in_proj",
            pg + "language_model.layers.1.self_attn.q_proj.lora_A",
        ):
            assert L.module_group(prefix + name) == "other", name
            assert not re.fullmatch(L.TARGET_MODULES_RE, prefix + name), name


def test_custom_ranks_and_alpha():
    cfg = Pi05ChunkConfig.tiny_test(lora_rank_language=4, lora_rank_action_expert=8, lora_alpha=2.0)
    pol = PI05ChunkPolicy(cfg)
    n = PROJ_PER_LAYER * cfg.tiny.depth
    assert lora_rank_report(pol.model) == {"language_model": {4: n}, "action_expert": {8: n}}
    scalings = {
        m.r["default"]: m.scaling["default"] for m in pol.model.modules() if hasattr(m, "lora_A")
    }
    assert scalings == {4: 0.5, 8: 0.25}
    with pytest.raises(ValueError, match="rank_language"):
        L.lora_config(rank_language=0)


def test_vision_tower_opt_in():
    """OpenPI's exact freeze filter also trains SigLIP: available as an opt-in."""
    pol = PI05ChunkPolicy(Pi05ChunkConfig.tiny_test(train_vision_tower=True))
    vision = [p for n, p in pol.inner.named_parameters() if "vision_tower" in n]
    assert vision and all(p.requires_grad for p in vision)


def test_config_round_trip_and_errors():
    cfg = Pi05ChunkConfig.tiny_test(seed=3, dtype="bfloat16")
    again = Pi05ChunkConfig.from_dict(json.loads(json.dumps(cfg.to_dict())))
    assert again == cfg
    assert Pi05ChunkConfig(pretrained="lerobot/pi05_base").tokenizer_name == (
        "google/paligemma-3b-pt-224"
    )
    bad = [
        dict(chunk_size=5),
        dict(dtype="float16"),
        dict(max_action_dim=4),
        dict(tiny=None),  # a random full-size base
        dict(pretrained="x"),  # pretrained and tiny together
    ]
    for kw in bad:
        with pytest.raises(ValueError):
            Pi05ChunkConfig.tiny_test(**kw)
    d = cfg.to_dict()
    with pytest.raises(ValueError, match="unknown"):
        Pi05ChunkConfig.from_dict({**d, "lora_rank": 8})
    with pytest.raises(ValueError, match="missing"):
        Pi05ChunkConfig.from_dict({k: v for k, v in d.items() if k != "seed"})
    with pytest.raises(ValueError):
        Pi05ChunkConfig.from_dict({**d, "tiny": {**d["tiny"], "depth": 0}})
    with pytest.raises(ValueError):
        TinyDims(vision_width=30, vision_heads=4)


@pytest.mark.parametrize(("d", "s"), [(0, 10), (3, 4), (4, 6), (2, 0), (10, 0), (5, 20)])
def test_prefix_weights_match_lerobot_exp_schedule(d, s):
    from lerobot.configs import RTCAttentionSchedule
    from lerobot.policies.rtc.configuration_rtc import RTCConfig
    from lerobot.policies.rtc.modeling_rtc import RTCProcessor

    ours = rtc_prefix_weights(d, s, 10)
    assert torch.all(ours[:d] == 1) and torch.all(ours[min(d + s, 10) :] == 0)
    assert torch.all(ours[d:].diff() <= 0)
    rtc = RTCProcessor(RTCConfig(prefix_attention_schedule=RTCAttentionSchedule.EXP))
    theirs = rtc.get_prefix_weights(d, min(d + s, 10), 10)
    torch.testing.assert_close(ours, theirs)
