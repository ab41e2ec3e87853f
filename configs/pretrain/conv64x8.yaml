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
  shift_pixels: 4       # the recipe's augmentation, so the backbone meets the same kind of images
  color_jitter: 0.1
