# the paper experiment's lit on the premise axis (premise.yaml)
base: [../lit.yaml, premise.yaml]
