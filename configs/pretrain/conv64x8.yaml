# Backbone pretraining of the premise experiment's architecture (issue 36; docs/pretraining.md): conv64x8, whose
# GroupNorm stem gives 64 visual tokens per camera, learns to answer questions about rendered scenes (lit-sim
# pretrain-data) and to say, at every agentview token, the colour and kind of the object there. The one stage names
# a conditioning that reads the images, so the checkpoint is a policy whose backbone.* tensors every variant loads
# with backbone_init.
variant: pretrain
stages:
  - {name: pretrain, conditioning: baseline}
model_config: configs/models/conv64x8.yaml
steps: 4500
batch_size: 64
lr: 1.0e-3
weight_decay: 0.01
warmup_steps: 300
min_lr_ratio: 0.05
grad_clip: 1.0
seed: 0
log_every: 50
checkpoint_every: 500
data:
  # no shift: the pointing and what-is-here targets are not moved with the image, and a 4-px shift moves an
  # object into the next 8-px token often (decision set, 500 steps: what-is-here colour 9.3% with the shift,
  # 14.7% without; gripper pointing 77% and 85%)
  shift_pixels: 0
  color_jitter: 0.1
