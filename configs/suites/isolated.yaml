# Targets with no obstacle in any layer: the gripper's tolerance and the detachment alone.
name: isolated
seed: 101
episodes: 50
mix: {isolated: 1.0}
