# the paper experiment's lit_direct_visual on the premise axis (premise.yaml)
base: [../lit_direct_visual.yaml, premise.yaml]
