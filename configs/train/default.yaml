# The shipped default policy (models/default.safetensors): LIT at the `bench` size, trained on `lit-sim collect`
# demonstrations (docs/results.md gives the recipe). A shorter schedule than `bench` so it trains within a session.
variant: lit
stage1_fraction: 0.3333  # paper: 10K of 30K steps
stages:
  - {name: stage1, conditioning: stage1, pose_decoder: none, freeze_backbone: true}
  - {name: stage2, conditioning: lit, pose_decoder: latent}
model_config: configs/models/bench.yaml
steps: 9000             # 3000 stage 1 + 6000 stage 2
batch_size: 32
flow_samples_per_obs: 4 # (tau, eps) draws per observation, one encoding
lr: 3.0e-4
weight_decay: 0.01
warmup_steps: 200
min_lr_ratio: 0.1
grad_clip: 1.0
pose_weight: 0.3
seed: 0
log_every: 10
checkpoint_every: 500
data:
  flip_images: false    # true for LIBERO renders (stored upside-down)
