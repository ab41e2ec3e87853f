# The recipe's first leg and the base of every later one (the shipped default's: recipe3h_leg.yaml, then
# recipe3hc_*.yaml, scripts/train_default.sh; docs/results.md):
# LIT exactly as the paper trains it (Stage 1 image-free and goal-conditioned, Stage 2 with the pose-supervised
# latent interface as the expert's only visual pathway), on the conv64 front end (a small convolutional stem on
# two 64x64 cameras), with DrQ-style random shifts. scripts/train_default.sh runs collect, train and evaluate.
variant: lit
stage1_fraction: 0.4     # paper: 10K of 30K steps (1/3); here 4000 of 10000, see docs/results.md
stages:
  - {name: stage1, conditioning: stage1, pose_decoder: none, freeze_backbone: true}
  - {name: stage2, conditioning: lit, pose_decoder: latent}
model_config: configs/models/conv64.yaml
steps: 10000           # 4000 stage 1 + 6000 stage 2: what fits a session here (~0.15 and ~0.4 s per step)
batch_size: 32
flow_samples_per_obs: 4 # (tau, eps) draws per observation, one encoding
lr: 3.0e-4
weight_decay: 0.01
warmup_steps: 300
min_lr_ratio: 0.1
grad_clip: 1.0
pose_weight: 0.3
seed: 0
log_every: 10
checkpoint_every: 1000
data:
  flip_images: false    # true for LIBERO renders (stored upside-down)
  shift_pixels: 4       # DrQ random shift: pad 4 px (edges repeated), crop back to 64x64 at random
  color_jitter: 0.1     # brightness and contrast x (1 +- 0.1)
