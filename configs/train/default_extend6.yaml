# Seventh leg (docs/results.md): Stage 2 continued from the sixth leg's policy (configs/train/default_extend5.yaml,
# runs/default_extend5/model.safetensors) on the same demonstrations (regrasps after slips, gentle lift start:
# data/sim64x50_regrasp), with a fresh warm-up and cosine schedule. One lever against the sixth leg: steps.
# LIT is unchanged: the latent interface stays the expert's only visual pathway.
variant: lit
init: runs/default_extend5/model.safetensors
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
seed: 6                 # another sampling stream than the earlier legs'
log_every: 10
checkpoint_every: 500
data:
  flip_images: false
  shift_pixels: 4
  color_jitter: 0.1
