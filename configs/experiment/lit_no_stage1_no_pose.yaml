# Table III: neither Stage 1 nor the pose decoder: the latent interface alone, all 10,000 steps.
base: ../train/default.yaml
variant: lit_no_stage1_no_pose
stages:
  - {name: train, conditioning: lit, pose_decoder: none}
