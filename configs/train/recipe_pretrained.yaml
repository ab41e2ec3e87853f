# The recipe lever "pretrained vs random backbone" (configs/eval/protocol.md, docs/results.md): default.yaml's
# LIT recipe exactly, but the backbone starts from the one `lit-train pretrain` made on rendered scenes
# (docs/pretraining.md) instead of a random initialisation; its vocabulary comes with it. Stage 1 keeps the
# backbone frozen as the paper does, so its image-free prior is learnt on pretrained language features.
variant: lit
stage1_fraction: 0.4
stages:
  - {name: stage1, conditioning: stage1, pose_decoder: none, freeze_backbone: true}
  - {name: stage2, conditioning: lit, pose_decoder: latent}
model_config: configs/models/conv64.yaml
backbone_init: models/pretrained/backbone_conv64.safetensors
steps: 10000
batch_size: 32
flow_samples_per_obs: 4
lr: 3.0e-4
weight_decay: 0.01
warmup_steps: 300
min_lr_ratio: 0.1
grad_clip: 1.0
pose_weight: 0.3
seed: 0
log_every: 10
checkpoint_every: 1000
data:
  flip_images: false
  shift_pixels: 4
  color_jitter: 0.1
