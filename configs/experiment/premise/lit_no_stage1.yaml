# the paper experiment's lit_no_stage1 on the premise axis (premise.yaml)
base: [../lit_no_stage1.yaml, premise.yaml]
