"""The ``pi05`` policy: LeRobot's PI05Policy with rank-16/32 LoRA (paper, Sec. IV).

``PI05ChunkPolicy`` (``modeling_pi05``) implements :class:`pipeline.policy.base.ChunkPolicy`;
``Pi05ChunkConfig`` (``configuration_pi05``) is its saved configuration; ``lora`` holds the
per-module LoRA patterns.  How to run the paper preset on a GPU: ``docs/pi05.md``.

Importing the package loads torch, safetensors and peft (``lora``); lerobot, transformers,
tokenizers and the Hub client are imported inside ``modeling_pi05``'s functions, when a
policy is built, loaded or run.  From this project it imports only
:mod:`pipeline.constants`, :mod:`pipeline.infra.atomic` and the policy interface
(:mod:`~pipeline.policy.base`, :mod:`~pipeline.policy.processor`); it must not import
:mod:`pipeline.policy.compact`.
"""

from pipeline.policy.pi05.configuration_pi05 import PALIGEMMA_TOKENIZER, Pi05ChunkConfig, TinyDims
from pipeline.policy.pi05.lora import apply_lora, lora_config, lora_rank_report, parameter_report
from pipeline.policy.pi05.modeling_pi05 import PI05ChunkPolicy

__all__ = [
    "PALIGEMMA_TOKENIZER",
    "PI05ChunkPolicy",
    "Pi05ChunkConfig",
    "TinyDims",
    "apply_lora",
    "lora_config",
    "lora_rank_report",
    "parameter_report",
]
