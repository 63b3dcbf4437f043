"""The ``compact`` policy: wheel-shipped MiniLM (+ LoRA) and EfficientNet-Lite0 backbones with a
small flow-matching action expert, sized for CPU training and inference (see
``modeling_compact``).  The heavy libraries (transformers, peft) load when a policy is built.

Importing the package loads torch.  From this project it imports only
:mod:`pipeline.constants`, :mod:`pipeline.infra.atomic` and the policy interface
(:mod:`~pipeline.policy.base`, :mod:`~pipeline.policy.processor`); it must not import
lerobot or :mod:`pipeline.policy.pi05`, so that a compact policy never loads pi0.5's
dependencies.
"""

from pipeline.policy.compact.backbones import FEATURES_VISION, FeatureCache, content_key
from pipeline.policy.compact.configuration_compact import CompactConfig
from pipeline.policy.compact.modeling_compact import FLOW_NOISE, FLOW_TIME, CompactPolicy

__all__ = [
    "FEATURES_VISION",
    "FLOW_NOISE",
    "FLOW_TIME",
    "CompactConfig",
    "CompactPolicy",
    "FeatureCache",
    "content_key",
]
