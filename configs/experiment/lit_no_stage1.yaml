# Table III: LIT without Stage 1 (the interface and the pose loss from the first step, all 10,000 steps).
base: ../train/default.yaml
variant: lit_no_stage1
stages:
  - {name: train, conditioning: lit, pose_decoder: latent}
