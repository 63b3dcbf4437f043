# The pipeline DAG: scenes -> plan -> render -> export -> features -> train -> aggregate ->
# bundle -> evaluate.
# Stages arrive with their issues.  Each stage is `stages/<name>.py`; its deps are that
# file plus the library code it uses (the stage's CODE) and its inputs; its params are
# the leaf keys of params.yaml it reads (the stage's PARAMS); every path here is the
# config's `paths.*` (tests/test_dvc.py checks all three agree).  The sharded outputs
# are `persist: true`: finished shards survive an interrupted run and are reused.
# params.yaml is generated: `python -m pipeline.config --write-params`.
# Each stage writes metrics/<stage>.json (every figure) and metrics/headline/<stage>.json (a
# few): the headline files are the `metrics:` DVC shows (`dvc metrics show`, `dvc exp show`).
stages:
  check_params:
    cmd: python -m stages.check_params
    deps:
      - stages/check_params.py
      - pipeline/constants.py
      - pipeline/config
      - pipeline/infra
    params:
      - params.yaml:
    outs:
      - metrics/check_params.json:
          cache: false
          persist: true
      - metrics/headline/check_params.json:
          cache: false
          persist: true
  scenes:
    cmd: python -m stages.scenes
    deps:
      - stages/scenes.py
      - pipeline/constants.py
      - pipeline/mj.py
      - pipeline/robot
      - pipeline/scene
      - metrics/check_params.json
    params:
      - scene.n_per_skill
      - scene.first_seed
      - scene.seed_stride
      - scene.max_retries
      - task.skills
    outs:
      - data/scenes:
          persist: true
      - metrics/scenes.json:
          cache: false
      - metrics/headline/scenes.json:
          cache: false
  plan:
    cmd: python -m stages.plan
    deps:
      - stages/plan.py
      - pipeline/constants.py
      - pipeline/mj.py
      - pipeline/robot
      - pipeline/scene
      - pipeline/planning
      - pipeline/expert
      - pipeline/tasks
      - pipeline/sim/clock.py
      - pipeline/sim/runner.py
      - pipeline/sim/episode.py
      - pipeline/sim/expert.py
      - pipeline/sim/synthesis.py
      - pipeline/sim/rollouts.py
      - data/scenes
      - metrics/check_params.json
    params:
      - task.skills
      - planner.name
      - planner.record_every
      - planner.settle
      - planner.perturb
    outs:
      - data/rollouts:
          persist: true
      - metrics/plan.json:
          cache: false
      - metrics/headline/plan.json:
          cache: false
  render:
    cmd: python -m stages.render
    deps:
      - stages/render.py
      - pipeline/constants.py
      - pipeline/mj.py
      - pipeline/robot
      - pipeline/scene
      - pipeline/planning
      - pipeline/expert
      - pipeline/tasks
      - pipeline/sim/clock.py
      - pipeline/sim/runner.py
      - pipeline/sim/episode.py
      - pipeline/sim/expert.py
      - pipeline/sim/synthesis.py
      - pipeline/sim/rollouts.py
      - pipeline/sim/render.py
      - pipeline/sim/replay.py
      - pipeline/data/encoding.py
      - pipeline/data/windows.py
      - pipeline/data/frames.py
      - data/rollouts
      - metrics/check_params.json
    params:
      - render.preset
      - render.width
      - render.height
    outs:
      - data/frames:
          persist: true
      - metrics/render.json:
          cache: false
      - metrics/headline/render.json:
          cache: false
  export:
    cmd: python -m stages.export
    deps:
      - stages/export.py
      - pipeline/constants.py
      - pipeline/data
      - data/frames
      - metrics/check_params.json
    params:
      - dataset.repo_id
      - dataset.target_windows
      - dataset.fps
      - dataset.vcodec
    outs:
      - data/dataset
      - metrics/export.json:
          cache: false
      - metrics/headline/export.json:
          cache: false
  features:
    cmd: python -m stages.features
    deps:
      - stages/features.py
      - pipeline/constants.py
      - pipeline/data
      - pipeline/policy
      - pipeline/train/data.py
      - pipeline/train/features.py
      - data/dataset
      - metrics/check_params.json
    params:
      - dataset.repo_id
      - policy.name
      - policy.vision_grid
      - policy.vision_layer
    outs:
      - data/features
      - metrics/features.json:
          cache: false
      - metrics/headline/features.json:
          cache: false
  train:
    cmd: python -m stages.train
    deps:
      - stages/train.py
      - pipeline/constants.py
      - pipeline/data
      - pipeline/policy
      - pipeline/train
      - data/dataset
      - data/features
      - metrics/check_params.json
    params:
      - dataset.repo_id
      - policy.name
      - policy.lora_rank_language
      - policy.lora_rank_action_expert
      - policy.flow_steps
      - policy.d_model
      - policy.expert_layers
      - policy.expert_heads
      - policy.context_layers
      - policy.pretrained
      - policy.dtype
      - policy.gradient_checkpointing
      - policy.velocity_dropout
      - policy.vision_grid
      - policy.vision_layer
      - policy.sample_noise_scale
      - policy.keypoints
      - train.steps
      - train.batch_size
      - train.lr_peak
      - train.lr_final
      - train.warmup_steps
      - train.weight_decay
      - train.grad_clip_norm
      - train.final_step
      - train.holdout_every
      - train.mixed_precision
      - train.log_every
      - train.ckpt_every
      - train.device
      - train.seed
      - train.event_repeat
    outs:
      - models/policy
      - metrics/train.json:
          cache: false
      - metrics/headline/train.json:
          cache: false
  missions:
    cmd: python -m stages.missions
    deps:
      - stages/missions.py
      - pipeline/constants.py
      - pipeline/mj.py
      - pipeline/scene
      - pipeline/tasks
      - pipeline/planning
      - pipeline/expert
      - pipeline/robot
      - pipeline/scenegraph
      - metrics/check_params.json
    params:
      - mission.families
      - mission.seeds_per_family
      - mission.seed_base
    outs:
      - data/missions
      - metrics/missions.json:
          cache: false
      - metrics/headline/missions.json:
          cache: false
  whole_task:
    cmd: python -m stages.whole_task
    deps:
      - stages/whole_task.py
      - pipeline/constants.py
      - pipeline/mj.py
      - pipeline/robot
      - pipeline/scene
      - pipeline/tasks
      - pipeline/planning
      - pipeline/expert
      - pipeline/runtime
      - pipeline/scenegraph
      - pipeline/perception
      - pipeline/baseline
      - pipeline/policy
      - pipeline/train/checkpoint.py
      - pipeline/sim/clock.py
      - pipeline/sim/runner.py
      - pipeline/sim/episode.py
      - pipeline/sim/expert.py
      - pipeline/sim/synthesis.py
      - pipeline/sim/onboard.py
      - pipeline/sim/render.py
      - pipeline/sim/rollouts.py
      - pipeline/sim/replay.py
      - pipeline/data
      - metrics/check_params.json
    params:
      - render.preset
      - render.width
      - render.height
      - dataset.fps
      - dataset.vcodec
      - runtime.realization
      - runtime.chunk_len
      - runtime.chunk_dt
      - runtime.t_target
      - runtime.t_lead
      - runtime.rtc_exec_horizon
      - runtime.obs_period
      - runtime.projection.back
      - runtime.projection.ahead
      - runtime.projection.min_improvement
      - runtime.projection.max_disagreement
      - runtime.bridge.durations
      - runtime.bridge.rates
      - runtime.bridge.min_suffix
      - runtime.realize.intervals
      - runtime.realize.max_iter
      - runtime.realize.cross_track
      - runtime.realize.along_track
      - runtime.limits.v_max
      - runtime.limits.a_max
      - runtime.limits.tilt_max
      - runtime.limits.body_rate_max
      - runtime.limits.yaw_rate_max
      - runtime.limits.joint_rate_fraction
      - runtime.limits.opt_tighten
      - runtime.limits.clearance
      - runtime.limits.whole_body
      - runtime.limits.whole_body_check
      - runtime.latency.native
      - runtime.latency.native_median
      - runtime.latency.native_log_sd
      - runtime.latency.native_min
      - runtime.latency.hold
      - runtime.latency.hold_window
      - runtime.oracle.noise_pos
      - runtime.oracle.noise_yaw
      - runtime.oracle.noise_joint
      - runtime.recovery.max_attempts
      - runtime.recovery.online_update
      - whole_task.families
      - whole_task.seeds_per_family
      - whole_task.seed_base
      - whole_task.repo_id
    outs:
      - data/whole_task:
          persist: true
      - metrics/whole_task.json:
          cache: false
      - metrics/headline/whole_task.json:
          cache: false
  whole_task_train:
    cmd: python -m stages.whole_task_train
    deps:
      - stages/whole_task_train.py
      - pipeline/constants.py
      - pipeline/data
      - pipeline/policy
      - pipeline/train
      - data/whole_task/dataset
      - metrics/check_params.json
    params:
      - policy.name
      - policy.lora_rank_language
      - policy.lora_rank_action_expert
      - policy.flow_steps
      - policy.d_model
      - policy.expert_layers
      - policy.expert_heads
      - policy.context_layers
      - policy.pretrained
      - policy.dtype
      - policy.gradient_checkpointing
      - policy.velocity_dropout
      - policy.vision_grid
      - policy.vision_layer
      - policy.sample_noise_scale
      - policy.keypoints
      - train.steps
      - train.batch_size
      - train.lr_peak
      - train.lr_final
      - train.warmup_steps
      - train.weight_decay
      - train.grad_clip_norm
      - train.final_step
      - train.holdout_every
      - train.mixed_precision
      - train.log_every
      - train.ckpt_every
      - train.device
      - train.seed
      - train.event_repeat
      - whole_task.repo_id
      - whole_task.train_steps
    outs:
      - models/whole_task_policy
      - metrics/whole_task_train.json:
          cache: false
      - metrics/headline/whole_task_train.json:
          cache: false
  aggregate:
    cmd: python -m stages.aggregate
    deps:
      - stages/aggregate.py
      - pipeline/constants.py
      - pipeline/mj.py
      - pipeline/aggregate
      - pipeline/runtime
      - pipeline/sim
      - pipeline/planning
      - pipeline/expert
      - pipeline/tasks
      - pipeline/scene
      - pipeline/robot
      - pipeline/policy
      - pipeline/data
      - pipeline/train
      - models/policy/final
      - data/dataset
      - data/features
      - metrics/check_params.json
    params:
      - task.skills
      - render.preset
      - render.width
      - render.height
      - dataset.repo_id
      - dataset.vcodec
      - policy.name
      - policy.lora_rank_language
      - policy.lora_rank_action_expert
      - policy.flow_steps
      - policy.d_model
      - policy.expert_layers
      - policy.expert_heads
      - policy.context_layers
      - policy.pretrained
      - policy.dtype
      - policy.gradient_checkpointing
      - policy.velocity_dropout
      - policy.vision_grid
      - policy.vision_layer
      - policy.sample_noise_scale
      - policy.keypoints
      - train.steps
      - train.batch_size
      - train.lr_peak
      - train.lr_final
      - train.warmup_steps
      - train.weight_decay
      - train.grad_clip_norm
      - train.final_step
      - train.holdout_every
      - train.mixed_precision
      - train.log_every
      - train.ckpt_every
      - train.device
      - train.seed
      - train.event_repeat
      - aggregate.rounds
      - aggregate.episodes_per_skill
      - aggregate.seed_base
      - aggregate.conditions
      - aggregate.method
      - aggregate.timeout
      - aggregate.replan_check_every
      - runtime.realization
      - runtime.chunk_len
      - runtime.chunk_dt
      - runtime.t_target
      - runtime.t_lead
      - runtime.rtc_exec_horizon
      - runtime.obs_period
      - runtime.projection.back
      - runtime.projection.ahead
      - runtime.projection.min_improvement
      - runtime.projection.max_disagreement
      - runtime.bridge.durations
      - runtime.bridge.rates
      - runtime.bridge.min_suffix
      - runtime.realize.intervals
      - runtime.realize.max_iter
      - runtime.realize.cross_track
      - runtime.realize.along_track
      - runtime.limits.v_max
      - runtime.limits.a_max
      - runtime.limits.tilt_max
      - runtime.limits.body_rate_max
      - runtime.limits.yaw_rate_max
      - runtime.limits.joint_rate_fraction
      - runtime.limits.opt_tighten
      - runtime.limits.clearance
      - runtime.limits.whole_body
      - runtime.limits.whole_body_check
      - runtime.latency.native
      - runtime.latency.native_median
      - runtime.latency.native_log_sd
      - runtime.latency.native_min
      - runtime.latency.hold
      - runtime.latency.hold_window
      - runtime.oracle.noise_pos
      - runtime.oracle.noise_yaw
      - runtime.oracle.noise_joint
      - runtime.recovery.max_attempts
      - runtime.recovery.online_update
    outs:
      - data/aggregate:
          persist: true
      - models/deployed_policy
      - metrics/aggregate.json:
          cache: false
      - metrics/headline/aggregate.json:
          cache: false
  bundle:
    cmd: python -m stages.bundle
    deps:
      - stages/bundle.py
      - pipeline/constants.py
      - pipeline/mj.py
      - pipeline/robot
      - pipeline/data
      - pipeline/policy
      - pipeline/train
      - pipeline/runtime/bundle
      - models/deployed_policy/final
      - models/deployed_policy/stats.json
      - data/missions
      - metrics/check_params.json
    params:
      - robot.name
      - runtime.realization
      - runtime.chunk_len
      - runtime.chunk_dt
      - runtime.t_target
      - runtime.t_lead
      - runtime.rtc_exec_horizon
      - runtime.obs_period
      - runtime.projection.back
      - runtime.projection.ahead
      - runtime.projection.min_improvement
      - runtime.projection.max_disagreement
      - runtime.bridge.durations
      - runtime.bridge.rates
      - runtime.bridge.min_suffix
      - runtime.realize.intervals
      - runtime.realize.max_iter
      - runtime.realize.cross_track
      - runtime.realize.along_track
      - runtime.limits.v_max
      - runtime.limits.a_max
      - runtime.limits.tilt_max
      - runtime.limits.body_rate_max
      - runtime.limits.yaw_rate_max
      - runtime.limits.joint_rate_fraction
      - runtime.limits.opt_tighten
      - runtime.limits.clearance
      - runtime.limits.whole_body
      - runtime.limits.whole_body_check
      - runtime.latency.native
      - runtime.latency.native_median
      - runtime.latency.native_log_sd
      - runtime.latency.native_min
      - runtime.latency.hold
      - runtime.latency.hold_window
      - runtime.oracle.noise_pos
      - runtime.oracle.noise_yaw
      - runtime.oracle.noise_joint
      - runtime.recovery.max_attempts
      - runtime.recovery.online_update
    outs:
      - models/bundle
      - models/bundle.tar
      - metrics/bundle.json:
          cache: false
      - metrics/headline/bundle.json:
          cache: false
  evaluate:
    cmd: python -m stages.evaluate
    deps:
      - stages/evaluate.py
      - pipeline/constants.py
      - pipeline/mj.py
      - pipeline/runtime
      - pipeline/sim
      - pipeline/planning
      - pipeline/expert
      - pipeline/tasks
      - pipeline/scene
      - pipeline/robot
      - pipeline/policy
      - pipeline/data
      - pipeline/eval
      - pipeline/scenegraph
      - pipeline/perception
      - pipeline/train
      - models/bundle
      - data/missions
      - models/whole_task_policy/final
      - data/aggregate/rounds.json
      - metrics/check_params.json
    params:
      - eval.trials_per_cell
      - eval.conditions
      - eval.tasks
      - eval.methods
      - eval.source
      - eval.lerobot_policy
      - eval.seed_base
      - eval.timeout
      - eval.missions.enabled
      - eval.missions.baseline
      - eval.missions.baseline_timeout
      - eval.missions.variants
      - eval.missions.ablation_families
      - eval.missions.ablation_per_family
      - eval.missions.source
      - eval.missions.method
      - eval.missions.condition
      - eval.missions.skill_timeout
    outs:
      - data/eval:
          persist: true
      - reports/evaluate
      - metrics/evaluate.json:
          cache: false
      - metrics/headline/evaluate.json:
          cache: false
metrics:
  - metrics/headline/check_params.json
  - metrics/headline/scenes.json
  - metrics/headline/plan.json
  - metrics/headline/render.json
  - metrics/headline/export.json
  - metrics/headline/features.json
  - metrics/headline/train.json
  - metrics/headline/aggregate.json
  - metrics/headline/missions.json
  - metrics/headline/whole_task.json
  - metrics/headline/whole_task_train.json
  - metrics/headline/bundle.json
  - metrics/headline/evaluate.json
