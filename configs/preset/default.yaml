# @package _global_
# The README's main job (`make repro`) on one 2-core CPU machine, well under an hour.
preset: default
scene:
  n_per_skill: 10
render:  # smaller than the paper's 224x224 so the compact policy trains on this CPU
  width: 128
  height: 128
policy:
  name: tiny
train:
  steps: 300
  batch_size: 8
  warmup_steps: 30
  device: cpu
eval:
  trials_per_cell: 2
