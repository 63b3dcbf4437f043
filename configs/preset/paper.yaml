# @package _global_
# The paper's full scale (meant for a GPU): 39,200 windows at 224x224, the
# pi0.5 LoRA recipe for 30,000 updates, ten trials per cell.  200 scenes per
# skill give about 55,000 windows (about 46 per episode, yield about 99 %); the
# export takes whole episodes round-robin over the skills up to 39,200.
preset: paper
scene:
  n_per_skill: 200
render:
  width: 224
  height: 224
dataset:
  target_windows: 39200
train:
  steps: 30000
  batch_size: 32
  warmup_steps: 1000
  device: cuda
eval:
  trials_per_cell: 10
