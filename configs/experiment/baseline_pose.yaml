# Table III: the baseline with the pose decoder on the backbone's last layer (all of H_L), weight 0.3.
base: ../train/default.yaml
variant: baseline_pose
stages:
  - {name: train, conditioning: baseline, pose_decoder: backbone}
