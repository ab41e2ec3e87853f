# A tiny LIT policy for the trainer's tests: every path of the model in milliseconds.
d_model: 32
n_layers: 2
n_heads: 2
mlp_ratio: 2
cameras: [agentview, wrist]
image_size: 16
patch_size: 8
max_lang_tokens: 16
state_dim: 8
action_dim: 7
horizon: 4
conditioning: lit
coupling: cross
n_latents: 8
interface_share: 2
n_goal_tokens: 2
pose_decoder: latent
flow_steps: 4
