# The three-hour recipe's third takeover round (configs/eval/protocol.md): Stage 2 continued from round 2's policy
# (runs/recipe3h_takeover2/model.safetensors) on all four sets: the demonstrations (data/sim64x50_regrasp) and the
# three rounds' takeovers (data/sim64x50_recipe3h_takeover, _takeover2, _takeover3: lit-sim collect --takeover
# runs/recipe3h_takeover2/model.safetensors --seed 7 --demos 30).
base: default_takeover.yaml
init: runs/recipe3h_takeover2/model.safetensors
seed: 11
