# First takeover round (docs/results.md): Stage 2 continued from the six-leg default of 2026-12-17
# (models/candidates/default_six_legs.safetensors, hash 15b5020d1ef2d0b2) on its own demonstrations (data/sim64x50_regrasp, 50 per task)
# plus takeover demonstrations: the default policy drives each attempt for a drawn number of steps, then the
# scripted expert takes over from wherever the episode is and only its steps are recorded
# (lit-sim collect --takeover models/candidates/default_six_legs.safetensors --seed 3 --demos 30:
# data/sim64x50_takeover).
# The data then shows the states the policy itself reaches (a wrong object approached, a drop in transit) with
# the expert's way out: DAgger's first round, the expert as the teacher. LIT is unchanged.
variant: lit
init: models/candidates/default_six_legs.safetensors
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
