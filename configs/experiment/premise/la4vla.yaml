# the paper experiment's la4vla on the premise axis (premise.yaml)
base: [../la4vla.yaml, premise.yaml]
