# The three-hour recipe's second design, third round (configs/eval/protocol.md, "focused on the tasks that fail"):
# Stage 2 continued from round 2's policy (runs/recipe3hb_takeover2/model.safetensors) on all four sets: the
# demonstrations and the three rounds' takeovers, the third's allocated by the round-2 policy's failures on the
# quick protocol (lit-sim collect --takeover runs/recipe3hb_takeover2/model.safetensors --seed 10:
# data/sim64x50_recipe3hb_takeover3).
base: default_takeover.yaml
init: runs/recipe3hb_takeover2/model.safetensors
seed: 14
