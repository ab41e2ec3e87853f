# Table III: LIT without the pose decoder in Stage 2 (Stage 1 as LIT's).
base: ../train/default.yaml
variant: lit_no_pose
stages:
  - {name: stage1, conditioning: stage1, pose_decoder: none, freeze_backbone: true}
  - {name: stage2, conditioning: lit, pose_decoder: none}
