# the paper experiment's baseline_pose on the premise axis (premise.yaml)
base: [../baseline_pose.yaml, premise.yaml]
