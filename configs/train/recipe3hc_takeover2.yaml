# The three-hour recipe's third design, second takeover round: Stage 2 continued from the first round's policy
# (runs/recipe3hc_takeover/model.safetensors) on all three sets: the demonstrations, the first round's takeovers
# and the second's (lit-sim collect --takeover runs/recipe3hc_takeover/model.safetensors --seed 12 --demos 30:
# data/sim64x50_recipe3hc_takeover2).
base: default_takeover.yaml
init: runs/recipe3hc_takeover/model.safetensors
seed: 17
