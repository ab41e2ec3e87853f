# Sixth leg (docs/results.md): Stage 2 continued from the fifth leg's policy (configs/train/default_extend4.yaml,
# runs/default_extend4/model.safetensors) on demonstrations that also show how to recover from a missed grasp:
# in a quarter of the grasps the object slips 3-4 cm away as the gripper closes, and the expert opens, retreats
# and grasps again (lit-sim collect --slip-prob 0.25). The fifth leg's policies stalled closed on nothing.
# LIT is unchanged: the latent interface stays the expert's only visual pathway.
variant: lit
init: runs/default_extend4/model.safetensors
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
seed: 5                 # another sampling stream than the earlier legs'
log_every: 10
checkpoint_every: 500
data:
  flip_images: false
  shift_pixels: 4
  color_jitter: 0.1
