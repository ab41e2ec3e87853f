# The three-hour recipe's second design, first takeover round (configs/eval/protocol.md): Stage 2 continued from
# the long leg (runs/recipe3h_leg/model.safetensors, configs/train/recipe3h_leg.yaml) on the demonstrations
# (data/sim64x50_regrasp) plus takeovers that leg drove (lit-sim collect --takeover
# runs/recipe3h_leg/model.safetensors --seed 8 --demos 30: data/sim64x50_recipe3hb_takeover). LIT unchanged.
base: default_takeover.yaml
init: runs/recipe3h_leg/model.safetensors
seed: 12                # another sampling stream than every earlier leg's
