"""LoRA for LeRobot's PI05Policy at the paper's per-module ranks (paper, Sec. IV).

The paper fine-tunes pi0.5 through OpenPI with rank-16 LoRA on the PaliGemma
language model and rank-32 LoRA on the action expert (OpenPI's ``gemma_2b_lora``
and ``gemma_300m_lora`` variants: LoRA on every attention and feed-forward
projection, ``alpha == rank``, i.e. a scaling of 1, no dropout).  LeRobot's own
PEFT defaults for pi05 (``PI05Policy._get_default_peft_targets``) take one rank
for all targets and only adapt the expert's q/v projections, so this module
builds the config itself with PEFT's ``rank_pattern`` / ``alpha_pattern``.

Module names (``named_modules`` of ``PI05Policy``; a ``PeftModel`` prefixes
``base_model.model.``, which the ``(?:.*\\.)?`` heads absorb):

* language model: ``model.paligemma_with_expert.paligemma.model.language_model.
  layers.<i>.{self_attn.{q,k,v,o}_proj, mlp.{gate,up,down}_proj}``
* action expert:  ``model.paligemma_with_expert.gemma_expert.model.
  layers.<i>.{self_attn.{q,k,v,o}_proj, mlp.{gate,up,down}_proj}``

Full size (18 layers each): 126 rank-16 modules (19.6 M LoRA parameters) and 126
rank-32 modules (13.9 M); with the trainable projections, 35.6 M of 4.18 B train.

Not adapted (and frozen by :func:`apply_lora`): the SigLIP vision tower (which
also has ``self_attn.{q,k,v}_proj`` layers: the patterns are anchored so that it
never matches), the multi-modal projector, token embeddings, RMS/adaRMS norms
(the expert's ``*_layernorm.dense`` modulation layers) and the unused LM heads.
"""

from __future__ import annotations

import re
from collections import Counter

from peft import LoraConfig, PeftModel, get_peft_model
from peft.tuners.lora import LoraLayer
from torch import nn

_PROJ = r"(?:self_attn\.[qkvo]_proj|mlp\.(?:gate|up|down)_proj)"
LANGUAGE_MODEL_RE = (
    r"(?:.*\.)?paligemma_with_expert\.paligemma\.model\.language_model\.layers\.\d+\." + _PROJ
)
ACTION_EXPERT_RE = r"(?:.*\.)?paligemma_with_expert\.gemma_expert\.model\.layers\.\d+\." + _PROJ
TARGET_MODULES_RE = f"(?:{LANGUAGE_MODEL_RE})|(?:{ACTION_EXPERT_RE})"
# The projections OpenPI trains in full next to the LoRA adapters (outside its "llm" filter).
PROJECTION_RE = r"(?:.*\.)?model\.(?:action_in_proj|action_out_proj|time_mlp_in|time_mlp_out)\..*"
VISION_RE = r"(?:.*\.)?paligemma\.model\.(?:vision_tower|multi_modal_projector)\..*"
LORA_PARAM_RE = r".*\.lora_(?:A|B)\..*"

GROUPS = ("language_model", "action_expert")


def lora_config(
    rank_language: int = 16,
    rank_action_expert: int = 32,
    alpha: float | None = None,
    dropout: float = 0.0,
) -> LoraConfig:
    """The paper's LoRA config: rank 16 on the language model, 32 on the action expert.

    ``alpha=None`` follows OpenPI (``alpha == rank`` per group, scaling 1); a number
    sets the same alpha for both groups.  ``dropout`` defaults to OpenPI's 0.
    """
    for name, r in (("rank_language", rank_language), ("rank_action_expert", rank_action_expert)):
        if int(r) != r or r < 1:
            raise ValueError(f"{name} must be a positive integer, got {r!r}")
    if not 0.0 <= dropout < 1.0:
        raise ValueError(f"dropout must be in [0, 1), got {dropout!r}")
    a_lang = float(rank_language if alpha is None else alpha)
    a_exp = float(rank_action_expert if alpha is None else alpha)
    return LoraConfig(
        r=int(rank_language),
        lora_alpha=a_lang,
        lora_dropout=float(dropout),
        bias="none",
        target_modules=TARGET_MODULES_RE,
        rank_pattern={
            LANGUAGE_MODEL_RE: int(rank_language),
            ACTION_EXPERT_RE: int(rank_action_expert),
        },
        alpha_pattern={LANGUAGE_MODEL_RE: a_lang, ACTION_EXPERT_RE: a_exp},
    )


def apply_lora(
    model: nn.Module,
    cfg: LoraConfig,
    *,
    train_projections: bool = True,
    train_vision_tower: bool = False,
) -> PeftModel:
    """Wrap ``model`` (a ``PI05Policy``) with LoRA; freeze everything else but the chosen extras.

    ``get_peft_model`` freezes every base parameter and injects the adapters in place
    (the ``PI05Policy`` object stays usable and now runs through them).  Then:

    * ``train_projections`` (default, as OpenPI): ``action_in_proj``,
      ``action_out_proj``, ``time_mlp_in``/``time_mlp_out`` train in full.
    * ``train_vision_tower`` (default off): OpenPI's LoRA freeze filter only freezes
      its ``llm`` params, so OpenPI also trains SigLIP and the projector in full;
      ``True`` reproduces that, the default keeps them frozen.
    """
    peft_model = get_peft_model(model, cfg)
    extra = []
    if train_projections:
        extra.append(PROJECTION_RE)
    if train_vision_tower:
        extra.append(VISION_RE)
    n_extra = 0
    for name, p in peft_model.named_parameters():
        if any(re.fullmatch(rx, name) for rx in extra):
            p.requires_grad_(True)
            n_extra += 1
    if extra and n_extra == 0:
        raise ValueError(f"apply_lora: no parameter matched {extra}: is this a PI05Policy?")
    return peft_model


def module_group(name: str) -> str:
    """Which LoRA group a module name belongs to: language_model, action_expert or other."""
    if re.fullmatch(LANGUAGE_MODEL_RE, name):
        return "language_model"
    if re.fullmatch(ACTION_EXPERT_RE, name):
        return "action_expert"
    return "other"


def lora_rank_report(model: nn.Module) -> dict[str, dict[int, int]]:
    """Per group, how many LoRA modules got which rank: ``{group: {rank: count}}``.

    Groups are ``language_model``, ``action_expert`` and ``other`` (which should
    stay empty: a non-empty ``other`` means a pattern matched something it should
    not).  Only groups with at least one adapted module appear.
    """
    counts: dict[str, Counter] = {}
    for name, module in model.named_modules():
        if not isinstance(module, LoraLayer):
            continue
        for adapter, r in module.r.items():
            if adapter in module.lora_A:
                counts.setdefault(module_group(name), Counter())[int(r)] += 1
    return {g: dict(sorted(c.items())) for g, c in counts.items()}


def parameter_report(model: nn.Module) -> dict[str, int]:
    """Total, trainable and LoRA-only parameter counts (for logs and tests)."""
    total = trainable = lora = 0
    for name, p in model.named_parameters():
        total += p.numel()
        if p.requires_grad:
            trainable += p.numel()
        if re.fullmatch(LORA_PARAM_RE, name):
            lora += p.numel()
    return {
        "total": total,
        "trainable": trainable,
        "lora": lora,
        "extra_trainable": trainable - lora,
    }
