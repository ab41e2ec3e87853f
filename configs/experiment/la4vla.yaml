# Table III: LA4VLA-style two stages: Stage 1 on language and state only (no goal pose), Stage 2 the baseline's
# direct conditioning on every backbone row.
base: ../train/default.yaml
variant: la4vla
stages:
  - {name: stage1, conditioning: language_state, pose_decoder: none, freeze_backbone: true}
  - {name: stage2, conditioning: baseline, pose_decoder: none}
