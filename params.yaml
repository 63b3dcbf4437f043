robot:
  name: uam
scene:
  n_per_skill: 140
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
  perturb: 0.05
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
  lora_rank_language: 0
  lora_rank_action_expert: 32
  flow_steps: 10
  d_model: 128
  expert_layers: 2
  expert_heads: 4
  context_layers: 0
  pretrained: null
  dtype: float32
  gradient_checkpointing: false
  velocity_dropout: 1.0
  vision_grid: 8
  vision_layer: mid
  sample_noise_scale: 0.0
  keypoints: 0
train:
  steps: 16000
  batch_size: 64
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
  event_repeat: 3
aggregate:
  rounds: 1
  episodes_per_skill: 40
  seed_base: 20000
  conditions:
  - C0
  - C1
  - C2
  - C3
  method: mpar
  timeout: 20.0
  replan_check_every: 4
runtime:
  realization: mpar
  chunk_len: 10
  chunk_dt: 0.25
  t_target: 0.3
  t_lead: 0.1
  rtc_exec_horizon: 4
  obs_period: 1.0
  projection:
    back: 0.5
    ahead: 0.5
    min_improvement: 0.1
    max_disagreement: 400.0
  bridge:
    durations:
    - 0.15
    - 0.2
    - 0.25
    - 0.3
    - 0.4
    - 0.5
    - 0.6
    - 0.8
    - 1.0
    - 1.2
    rates:
    - 1.0
    - 0.6
    min_suffix: 0.5
  realize:
    intervals: 4
    max_iter: 12
    cross_track: 400.0
    along_track: 40.0
  limits:
    v_max: 0.8
    a_max: 1.2
    tilt_max: 0.4
    body_rate_max: 1.5
    yaw_rate_max: 1.0
    joint_rate_fraction: 1.0
    opt_tighten: 0.1
    clearance: 0.03
    whole_body: true
    whole_body_check: 0.5
  latency:
    native: distribution
    native_median: 0.08
    native_log_sd: 0.2
    native_min: 0.03
    hold: 0.25
    hold_window:
    - 1.0
    - 4.0
  oracle:
    noise_pos: 0.0
    noise_yaw: 0.0
    noise_joint: 0.0
  recovery:
    max_attempts: 2
    online_update: true
mission:
  families:
  - water_plant
  - water_then_discard
  - discard_empty_bottle
  - store_rect_block
  - store_fan_block
  seeds_per_family: 4
  seed_base: 9000
whole_task:
  families:
  - water_plant
  - water_then_discard
  - discard_empty_bottle
  - store_rect_block
  - store_fan_block
  seeds_per_family: 3
  seed_base: 0
  repo_id: local/uam-whole-task
  train_steps: 2000
eval:
  trials_per_cell: 5
  conditions:
  - C0
  - C1
  - C2
  - C3
  tasks:
  - grasp_rect_block
  - water_plant
  - store_block
  methods:
  - rtc_direct
  - nominal_time
  - mpar
  source: policy
  lerobot_policy: null
  seed_base: 7000
  timeout: 25.0
  missions:
    enabled: true
    baseline: true
    baseline_timeout: 60.0
    variants:
    - full
    - -G
    - -R
    - -H
    - full+recovery
    ablation_families:
    - store_rect_block
    - water_plant
    - water_then_discard
    ablation_per_family: 2
    source: policy
    method: mpar
    condition: C0
    skill_timeout: 25.0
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
  features: data/features
  policy: models/policy
  aggregate: data/aggregate
  deployed_policy: models/deployed_policy
  bundle: models/bundle
  missions: data/missions
  whole_task: data/whole_task
  whole_task_policy: models/whole_task_policy
  evaluation: data/eval
  report: reports/evaluate
  metrics: metrics
demo:
  task: grasp_bottle
  seed: 7
  cruise_speed: 0.8
preset: default
