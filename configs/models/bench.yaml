# The `bench` LIT policy: sized so that a full two-stage `lit` run (configs/train/bench.yaml) trains in about
# an hour on 2 CPU cores. Fewer tokens than `small` (32x32 images: 16 patches per camera; K = 32 latents)
# because token count, not parameters, drives the CPU training cost.
d_model: 64
n_layers: 4
n_heads: 4
mlp_ratio: 4
cameras: [agentview, wrist]
image_size: 32
patch_size: 8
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
