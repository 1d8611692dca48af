# One or two obstacles in the top layer only (stage 3: the wider drag).
name: top
seed: 104
episodes: 50
mix: {top: 1.0}
