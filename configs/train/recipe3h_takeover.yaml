# The three-hour recipe's first takeover round (configs/eval/protocol.md, "A recipe within three hours"):
# Stage 2 continued from the paper-experiment LIT leg (models/experiment/lit_s0.safetensors: configs/experiment/
# lit.yaml, 10,000 steps from a random backbone on data/sim64x50_regrasp) on those demonstrations plus takeovers
# that leg drove (lit-sim collect --takeover models/experiment/lit_s0.safetensors --seed 5 --demos 30:
# data/sim64x50_recipe3h_takeover). Same schedule as the shipped default's rounds; LIT unchanged.
base: default_takeover.yaml
init: models/experiment/lit_s0.safetensors
seed: 9                 # another sampling stream than every earlier leg's
