# The three-hour recipe's second takeover round: Stage 2 continued from the first round's policy
# (runs/recipe3h_takeover/model.safetensors) on all three sets, as DAgger aggregates its rounds: the
# demonstrations (data/sim64x50_regrasp), the first round's takeovers and the second's (lit-sim collect --takeover
# runs/recipe3h_takeover/model.safetensors --seed 6 --demos 30: data/sim64x50_recipe3h_takeover2).
base: default_takeover.yaml
init: runs/recipe3h_takeover/model.safetensors
seed: 10
