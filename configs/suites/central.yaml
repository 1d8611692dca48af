# One to three obstacles in the central layer only (stage 2: drag-push rounds).
name: central
seed: 103
episodes: 50
mix: {central: 1.0}
