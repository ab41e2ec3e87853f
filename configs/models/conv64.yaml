# The recipe's LIT policy (docs/results.md, "Recipe"): the `bench` sizes with a ViT-hybrid front end. Two 64x64
# cameras go through a small convolutional stem (four 3x3 stride-2 layers of 16, 32, 64, 128 channels with GELU),
# whose 4x4 feature map gives 16 visual tokens per camera: the same 32 visual tokens as `bench`, at twice the
# resolution, with overlapping receptive fields instead of 8x8 linear patches of a 32x32 image.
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
