# The premise experiment's axis (issue 36; configs/eval/protocol.md, "LIT where its premise holds"): every arm is
# the paper's experiment's variant (../<variant>.yaml: its stages, on the shipped recipe's first leg) on the premise
# architecture (conv64x8: 128 visual tokens against K = 32 latents), started from the gated pretrained backbone,
# with the paper's split of the budget: one third of the 10,000 steps image-free.
model_config: configs/models/conv64x8.yaml
backbone_init: models/pretrained/backbone_conv64x8.safetensors
stage1_fraction: 0.3333333333
