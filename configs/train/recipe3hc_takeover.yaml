# The three-hour recipe's third design, first takeover round (configs/eval/protocol.md): Stage 2 continued from
# the second leg (runs/recipe3hc_leg2/model.safetensors) on the demonstrations plus takeovers that leg drove
# (lit-sim collect --takeover runs/recipe3hc_leg2/model.safetensors --seed 11 --demos 30:
# data/sim64x50_recipe3hc_takeover). LIT unchanged.
base: default_takeover.yaml
init: runs/recipe3hc_leg2/model.safetensors
seed: 16
