# the paper experiment's baseline on the premise axis (premise.yaml)
base: [../baseline.yaml, premise.yaml]
