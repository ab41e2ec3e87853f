# Table III: LIT whose Stage-2 expert also reads the visual rows directly (C_l = [Z_l; H_l^vis]).
base: ../train/default.yaml
variant: lit_direct_visual
stages:
  - {name: stage1, conditioning: stage1, pose_decoder: none, freeze_backbone: true}
  - {name: stage2, conditioning: lit_direct_visual, pose_decoder: latent}
