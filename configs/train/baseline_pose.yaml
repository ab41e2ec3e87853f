# Table III, baseline + pose supervision: the pose decoder reads the final-layer backbone features.
variant: baseline_pose
stages:
  - {name: train, conditioning: baseline, pose_decoder: backbone}
model_config: configs/models/small.yaml
steps: 30000            # all stages together: every variant gets the same budget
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
checkpoint_every: 1000
data:
  flip_images: false    # true for LIBERO renders (stored upside-down)
