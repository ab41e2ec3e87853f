# The three-hour recipe's third design (configs/eval/protocol.md): a second leg, 30,000 more Stage-2 steps from
# the second design's 16,000-step leg (runs/recipe3h_leg/model.safetensors, configs/train/recipe3h_leg.yaml) on
# the same demonstrations (data/sim64x50_regrasp), a warm restart as the shipped recipe's legs 2-6 were: the
# leg's loss was still falling when it ended (0.171 -> 0.164 over its last 2,000 steps). LIT unchanged.
base: default_takeover.yaml
init: runs/recipe3h_leg/model.safetensors
steps: 30000
seed: 15                # another sampling stream than every earlier leg's
