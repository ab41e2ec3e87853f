# Baseline (paper Table II): one stage, the expert reads every backbone layer's language, state and visual rows,
# no pose supervision; all 10,000 steps of the recipe's budget (../train/default.yaml).
base: ../train/default.yaml
variant: baseline
stages:
  - {name: train, conditioning: baseline, pose_decoder: none}
