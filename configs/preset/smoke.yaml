# @package _global_
# Tests and CI: one scene per skill, tiny images, a few training steps, serial.
preset: smoke
scene:
  n_per_skill: 1
render:
  width: 64
  height: 64
policy:
  name: tiny
train:
  steps: 4
  batch_size: 2
  warmup_steps: 1
  device: cpu
eval:
  trials_per_cell: 1
