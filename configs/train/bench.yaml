# LIT at the `bench` size: both stages in about an hour on 2 CPU cores (docs/performance.md, "Training").
variant: lit
stage1_fraction: 0.3333  # paper: 10K of 30K steps
stages:
  - {name: stage1, conditioning: stage1, pose_decoder: none, freeze_backbone: true}
  - {name: stage2, conditioning: lit, pose_decoder: latent}
model_config: configs/models/bench.yaml
steps: 18000            # ~0.07 s (stage 1) and 0.18-0.36 s (stage 2) per step measured here: 45-80 min
batch_size: 32
flow_samples_per_obs: 4 # (tau, eps) draws per observation, one encoding
lr: 3.0e-4
weight_decay: 0.01
warmup_steps: 500
min_lr_ratio: 0.1
grad_clip: 1.0
pose_weight: 0.3
seed: 0
log_every: 10
checkpoint_every: 2000
data:
  flip_images: false    # true for LIBERO renders (stored upside-down)
