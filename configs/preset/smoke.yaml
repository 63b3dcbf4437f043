# @package _global_
defaults:
  - override /policy: compact
  - override /executor: serial
# Tests and CI: one scene per skill, tiny images, a few training steps, serial.
preset: smoke
scene:
  n_per_skill: 1
render:
  width: 64
  height: 64
train:
  steps: 4
  batch_size: 2
  lr_peak: 1.0e-3
  lr_final: 1.0e-4
  warmup_steps: 1
  holdout_every: 3  # 2 of the 6 episodes held out
  log_every: 1
  device: cpu
mission:  # one mission scene
  families: [water_plant]
  seeds_per_family: 1
whole_task:  # one complete mission, trained for fewer updates than the local skills
  families: [water_plant]
  seeds_per_family: 1
  train_steps: 3
eval:  # one short trial per method on one task, C2, with the (untrained) policy
  trials_per_cell: 1
  conditions: [C2]
  tasks: [grasp_rect_block]
  timeout: 2.0
  missions:  # the full system with and without recovery, each skill cut short, a short baseline
    variants: [full, full+recovery]
    skill_timeout: 2.0
    baseline_timeout: 3.0
aggregate:  # one round of one short rollout per skill, each checked against a replan
  rounds: 1
  episodes_per_skill: 1
  timeout: 1.0
  replan_check_every: 1
