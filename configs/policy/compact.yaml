# The CPU policy: MiniLM (rank-16 LoRA on attention) + frozen EfficientNet-Lite0 +
# a flow-matching transformer over the 10 action tokens (pipeline/policy/compact/).
name: compact
lora_rank_language: 16
lora_rank_action_expert: 32  # pi05 only
flow_steps: 10
d_model: 128
expert_layers: 2
expert_heads: 4
context_layers: 0  # self-attention layers over the image, text and state tokens before the expert
pretrained: null  # pi05 only
dtype: float32  # pi05 only
gradient_checkpointing: false  # pi05 only
velocity_dropout: 0.0  # share of training samples with v^B hidden (1.0: never seen)
vision_grid: 2  # EfficientNet's last feature map average-pooled to 2 x 2 tokens per camera
vision_layer: head  # the final 1280-channel map; mid: block 10's 112 channels at 1/16; early: block 4's 40 at 1/8
sample_noise_scale: 1.0  # sampling starts from noise x this (0: one deterministic chunk per call)
keypoints: 0  # instruction-conditioned spatial-softmax keypoints per camera (0: none)
