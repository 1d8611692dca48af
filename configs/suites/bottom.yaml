# One or two obstacles in the bottom layer only (stage 1: the push P0 -> P1).
name: bottom
seed: 102
episodes: 50
mix: {bottom: 1.0}
