# Ninth leg (docs/results.md): Stage 2 continued from the eighth leg's policy
# (runs/default_extend7/model.safetensors) on three times the sixth leg's demonstrations: layout seeds 0, 1 and 2
# (data/sim64x50_regrasp, data/sim64x50_regrasp_s1, data/sim64x50_regrasp_s2: lit-sim collect --seed N; layout
# seeds N * 1000003 + attempt, disjoint from every evaluation seed), 150 per task. Same steps and schedule as
# the eighth leg. LIT is unchanged: the latent interface stays the expert's only visual pathway.
variant: lit
init: runs/default_extend7/model.safetensors
stages:
  - {name: stage2, conditioning: lit, pose_decoder: latent}
model_config: configs/models/conv64.yaml
steps: 6000
batch_size: 32
flow_samples_per_obs: 4
lr: 3.0e-4
weight_decay: 0.01
warmup_steps: 300
min_lr_ratio: 0.1
grad_clip: 1.0
pose_weight: 0.3
seed: 8                 # another sampling stream than the earlier legs'
log_every: 10
checkpoint_every: 500
data:
  flip_images: false
  shift_pixels: 4
  color_jitter: 0.1
