robot:
  name: uam
scene:
  n_per_skill: 10
  first_seed: 0
  seed_stride: 100000
  max_retries: 100
task:
  skills:
  - grasp_bottle
  - grasp_rect_block
  - grasp_fan_block
  - water_plant
  - store_block
  - discard_bottle
  missions:
  - water_plant
  - water_then_discard
  - discard_empty_bottle
  - store_rect_block
  - store_fan_block
planner:
  name: wholebody
  record_every: 25
  settle: 0.5
render:
  preset: fast
  width: 128
  height: 128
dataset:
  repo_id: local/uam-wholebody
  target_windows: null
  fps: 4
  vcodec: libsvtav1
policy:
  name: compact
  lora_rank_language: 16
  lora_rank_action_expert: 32
  flow_steps: 10
  d_model: 128
  expert_layers: 2
  expert_heads: 4
  pretrained: null
  dtype: float32
  gradient_checkpointing: false
train:
  steps: 800
  batch_size: 16
  lr_peak: 0.001
  lr_final: 0.0001
  warmup_steps: 50
  weight_decay: 0.01
  grad_clip_norm: 1.0
  final_step: null
  holdout_every: 7
  mixed_precision: auto
  log_every: 20
  ckpt_every: null
  device: cpu
  seed: 0
runtime:
  realization: mpar
  chunk_len: 10
  chunk_dt: 0.25
eval:
  trials_per_cell: 2
  conditions:
  - C0
  - C1
  - C2
  - C3
tracking:
  enabled: true
  experiment: uam-pipeline
  db: mlruns.db
  artifacts: mlartifacts
executor:
  kind: process
  workers: 2
  task_timeout_s: 600
  ray_address: null
paths:
  scenes: data/scenes
  rollouts: data/rollouts
  frames: data/frames
  dataset: data/dataset
  policy: models/policy
  metrics: metrics
demo:
  task: grasp_bottle
  seed: 7
  cruise_speed: 0.8
preset: default
