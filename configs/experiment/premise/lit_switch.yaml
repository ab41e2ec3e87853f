# The switch ablation (issue 36, deliverable 4; configs/eval/protocol.md): lit on the premise axis, except that
# Stage 2's first 1,000 steps (15% of its 6,667) keep the expert as Stage 1 left it while the interface, the pose
# decoder and the backbone train, so the latents learn to condition the Stage-1 prior before the expert adapts to
# them. Why 1,000: at the switch of the paper's experiment the action loss needed ~3,000 Stage-2 steps to get back
# to Stage 1's level; a third of that is enough for the interface to move off its fresh initialisation, and leaves
# the expert 85% of Stage 2. The paper leaves the switch open (fresh optimiser, warm-up, the interface's start):
# docs/training.md, "At the switch".
base: [../lit.yaml, premise.yaml]
stages:
  - {name: stage1, conditioning: stage1, pose_decoder: none, freeze_backbone: true}
  - {name: stage2, conditioning: lit, pose_decoder: latent, freeze_expert_steps: 1000}
