# conv64 with a GroupNorm after each convolution of its stem (8 groups): the pretraining diagnosis's lever (issue 36,
# docs/pretraining.md, "Why pretraining learnt nothing"); otherwise configs/models/conv64.yaml.
d_model: 64
n_layers: 4
n_heads: 4
mlp_ratio: 4
cameras: [agentview, wrist]
image_size: 64
patch_size: 16
visual_stem: conv
stem_width: 16
max_lang_tokens: 32
state_dim: 8
action_dim: 7
horizon: 8
conditioning: lit
coupling: cross
n_latents: 32
interface_share: 2
n_goal_tokens: 4
pose_decoder: latent
flow_steps: 10
stem_groups: 8
