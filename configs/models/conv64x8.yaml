# The premise experiment's architecture (issue 36; docs/results.md, "LIT where its premise holds"): conv64 with a
# visual surplus for the latent interface to select from. The convolutional stem stops one layer earlier (three
# 3x3 stride-2 layers of 32, 64, 128 channels), so each 64x64 camera gives an 8x8 map: 64 visual tokens per camera,
# 128 in all, against K = 32 latents (4:1; the paper's K = 100 reads several hundred VLM tokens). K = 100 with
# 200+ tokens does not train here (docs/performance.md: ~1.7 s per Stage-2 step at d = 128), so K and the token
# count are scaled down together, keeping the surplus. Stem width 32 beat 16 on the protocol's decision set (mean
# held-out accuracy 56.1 against 47.8 at 1,500 steps); the first pretrained backbone had 16.
d_model: 64
n_layers: 4
n_heads: 4
mlp_ratio: 4
cameras: [agentview, wrist]
image_size: 64
patch_size: 8
visual_stem: conv
stem_width: 32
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
