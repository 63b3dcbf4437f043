# AdamW, cosine decay 2.5e-5 -> 2.5e-6 after 1,000 warm-up steps, batch 32,
# 30,000 updates (paper, Sec. IV).  Presets scale the steps down.  Weight decay,
# clipping and betas (0.9, 0.95) are OpenPI's pi0.5 values (the paper does not say).
steps: 30000
batch_size: 32
lr_peak: 2.5e-5
lr_final: 2.5e-6
warmup_steps: 1000
weight_decay: 0.01
grad_clip_norm: 1.0
final_step: null  # the checkpoint kept: null = steps - 1 (the paper's step 29,999)
holdout_every: 7  # every 7th episode held out for the offline error (coprime with 6 skills)
mixed_precision: auto  # bf16 on a CUDA device that has it, else fp32
log_every: 10
ckpt_every: null  # null: only the final step and the last step
device: cuda
seed: 0
event_repeat: 1  # each window whose chunk closes or releases the gripper, per epoch
