# pi0.5 through LeRobot with rank-16 LoRA on the PaliGemma language model and rank-32
# on the action expert (paper, Sec. IV); the rest frozen.  GPU: see docs/pi05.md.
name: pi05
lora_rank_language: 16
lora_rank_action_expert: 32
flow_steps: 10
d_model: 128  # compact only
expert_layers: 2  # compact only
expert_heads: 4  # compact only
context_layers: 0  # compact only
pretrained: lerobot/pi05_base  # a local folder or a hub id (null: tiny random, for tests)
dtype: bfloat16
gradient_checkpointing: true
velocity_dropout: 0.0  # compact only
vision_grid: 2  # compact only
vision_layer: head  # compact only
sample_noise_scale: 1.0  # compact only
keypoints: 0  # compact only
