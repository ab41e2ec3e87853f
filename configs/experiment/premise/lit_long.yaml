# LIT with as many image-conditioned Stage-2 steps as the baseline's whole run (10,000), Stage 1 as lit.yaml's
# (3,333) on top: what the shorter visual budget of the paper's split costs here (issue 36, deliverable 4)
base: [../lit.yaml, premise.yaml]
steps: 13333
stage1_fraction: 0.25
