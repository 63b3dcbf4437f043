"""The ``compact`` policy: wheel-shipped MiniLM (+ LoRA) and EfficientNet-Lite0 backbones with a
small flow-matching action expert, sized for CPU training and inference (see
``modeling_compact``).  The heavy libraries (transformers, peft) load when a policy is built.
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
