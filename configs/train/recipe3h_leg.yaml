# The three-hour recipe's second design (configs/eval/protocol.md, "A three-hour recipe, second design"): the
# shipped recipe's first leg made longer, 16,000 steps (4,000 Stage 1 + 12,000 Stage 2) from a random backbone,
# trained on both cores (--nproc 2 --threads 1); two takeover rounds follow (recipe3hb_takeover{,2}.yaml).
base: default.yaml
steps: 16000
stage1_fraction: 0.25
