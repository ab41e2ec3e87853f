# Second takeover round (DAgger's second round, docs/results.md): Stage 2 continued from the first round's
# policy (runs/default_takeover/model.safetensors, configs/train/default_takeover.yaml) on everything so far:
# the default's demonstrations (data/sim64x50_regrasp), the first round's takeovers (data/sim64x50_takeover,
# driven by the shipped default) and the second round's (data/sim64x50_takeover2: lit-sim collect --takeover
# runs/default_takeover/model.safetensors --seed 4 --demos 30), as DAgger aggregates its rounds. LIT unchanged.
variant: lit
init: runs/default_takeover/model.safetensors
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
