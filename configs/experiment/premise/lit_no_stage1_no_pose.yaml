# the paper experiment's lit_no_stage1_no_pose on the premise axis (premise.yaml)
base: [../lit_no_stage1_no_pose.yaml, premise.yaml]
