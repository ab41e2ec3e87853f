# The `small` LIT policy of docs/model.md: d=128, L=4, K=100, two 64x64 cameras, H=8, N=10.
d_model: 128
n_layers: 4
n_heads: 4
mlp_ratio: 4
cameras: [agentview, wrist]
image_size: 64
patch_size: 8
max_lang_tokens: 32
state_dim: 8
action_dim: 7
horizon: 8
conditioning: lit
coupling: cross
n_latents: 100
interface_share: 2
n_goal_tokens: 4
pose_decoder: latent
flow_steps: 10
