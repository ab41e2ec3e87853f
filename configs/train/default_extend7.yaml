# Eighth leg (docs/results.md): Stage 2 continued from the sixth leg's policy (the shipped default,
# runs/default_extend5/model.safetensors) on twice the demonstrations: the sixth leg's 50 per task
# (data/sim64x50_regrasp, layout seed 0) and 50 more per task on other layouts (data/sim64x50_regrasp_s1,
# lit-sim collect --seed 1; layout seeds 1000003 + attempt, disjoint from every evaluation seed). One lever
# against the seventh leg (same steps, same schedule, same data once): demonstrations per task.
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
seed: 7                 # another sampling stream than the earlier legs'
log_every: 10
checkpoint_every: 500
data:
  flip_images: false
  shift_pixels: 4
  color_jitter: 0.1
