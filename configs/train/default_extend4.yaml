# Fifth leg of the default policy's recipe (docs/results.md): Stage 2 continued from the fourth leg's
# policy (configs/train/default_extend3.yaml, runs/default_extend3/model.safetensors) on demonstrations whose
# expert never waits in place: closing and opening end when the fingers come to rest (sim/expert.cpp). The
# earlier demonstrations held 1-6 steps at rest, fingers closed, labelled "stay", and the policy stalled there.
# LIT is unchanged: the latent interface stays the expert's only visual pathway.
variant: lit
init: runs/default_extend3/model.safetensors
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
seed: 4                 # another sampling stream than the earlier legs'
log_every: 10
checkpoint_every: 500
data:
  flip_images: false
  shift_pixels: 4
  color_jitter: 0.1
