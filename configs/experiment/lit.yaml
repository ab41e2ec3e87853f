# The paper's experiment (docs/results.md, "The paper's experiment"; protocol in configs/eval/protocol.md):
# every variant is the shipped recipe's first leg (../train/default.yaml: conv64, 10,000 steps, batch 32 x 4 flow
# samples, the same optimiser, augmentation and data) and differs from it only in its stages. This one is LIT
# itself: Stage 1 image-free and goal-conditioned (4,000 steps, backbone frozen), Stage 2 the pose-supervised
# latent interface as the expert's only visual pathway (6,000 steps).
base: ../train/default.yaml
