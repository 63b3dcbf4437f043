# @package _global_
defaults:
  - override /policy: compact
# The README's main job (`make repro`) on one 2-core CPU machine, about an hour cold.
preset: default
scene:  # 140 expert episodes per skill, 840 in all: about the paper's 39,200 windows
  n_per_skill: 140
render:  # smaller than the paper's 224x224 so the compact policy trains on this CPU
  width: 128
  height: 128
policy:  # CPU-sized recipe (configs/policy/compact.yaml keeps the paper's rank-16 LoRA):
  lora_rank_language: 0  # MiniLM frozen, its features cached: an update is ~7x cheaper
  velocity_dropout: 1.0  # the policy never sees v^B (no "keep moving" shortcut)
  # EfficientNet block 10's 8 x 8 map (112 channels, 64 tokens per camera, 16 px each): the
  # head's 4 x 4 map (32 px a token) gave 15/60 local MPAR trials, this 26/60
  # (docs/policy_variants.md)
  vision_layer: mid
  vision_grid: 8
  # one deterministic chunk per observation (the flow from the prior's mean): policy 0
  # (batch 64) gave 39/60 local MPAR trials with it, 36/60 with sampled noise
  sample_noise_scale: 0.0
train:  # the compact policy from its pretrained backbones, ~20 min on 2 cores (features cached)
  steps: 16000
  # 64 (1.0M samples, ~27 epochs): held-out error 3.9 cm, 26/60 -> 36/60 local MPAR trials
  # against batch 16 (underfitted: the loss still fell at the end)
  batch_size: 64
  # each window whose chunk closes or releases the gripper (16 % of them: the last 2.5 s
  # before a grasp or release, where the policy stopped short) three times per epoch
  event_repeat: 3
  lr_peak: 1.0e-3
  lr_final: 1.0e-4
  warmup_steps: 50
  log_every: 20
  device: cpu
runtime:
  # the policy asked at most once a second, so ~1 s of each 2.5 s chunk runs (4 entries):
  # asked every 0.25 s, only entries 0-1 ran, and gripper events and the lift after a
  # grasp, which the policy kept predicting 3-7 entries ahead, never came
  obs_period: 1.0
aggregate:  # one DAgger round (docs/policy_variants.md: success after each); each round
  # retrains on the union (~20 min), so two no longer fit the main job's 2 hours
  rounds: 1
mission:  # at least 4 missions per family, so Table I can tell methods apart
  seeds_per_family: 4
whole_task:  # 3 complete missions per family for the monolithic baseline
  seeds_per_family: 3
  # its ~1,700 windows are 4 % of the local skills': 16,000 updates of 64 were about 600
  # passes over them (the loss fell to 0.006) and 18 of the main job's minutes; 2,000
  # updates are still 75 passes, three times the local policy's 27
  train_steps: 2000
eval:
  trials_per_cell: 5  # 60 paired local trials per method (2 per cell could not tell them apart)
  timeout: 25.0  # simulated s per trial (the expert needs 8-14 s)
  missions:
    ablation_per_family: 2
    skill_timeout: 25.0
    baseline_timeout: 60.0
