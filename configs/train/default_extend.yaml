# Second leg of the shipped default policy's recipe (docs/results.md, "Recipe"): Stage 2 continued from the
# first leg's finished policy (configs/train/default.yaml, runs/default/model.safetensors) with a fresh warm-up
# and cosine schedule (a warm restart, as SGDR). Every tensor, the vocabulary and the normalisation come from
# `init`; LIT is unchanged: the latent interface stays the expert's only visual pathway.
variant: lit
init: runs/default/model.safetensors
stages:
  - {name: stage2, conditioning: lit, pose_decoder: latent}
model_config: configs/models/conv64.yaml
steps: 12000
batch_size: 32
flow_samples_per_obs: 4
lr: 3.0e-4
weight_decay: 0.01
warmup_steps: 300
min_lr_ratio: 0.1
grad_clip: 1.0
pose_weight: 0.3
seed: 1                 # another sampling stream than the first leg's
log_every: 10
checkpoint_every: 1000
data:
  flip_images: false
  shift_pixels: 4
  color_jitter: 0.1
