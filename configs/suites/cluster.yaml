# Like the paper's field test (Section 3.1.3): 109 attempts on ripe targets that all have
# obstacles in at least one layer, most in two or three layers.
name: cluster
seed: 105
episodes: 109
mix: {cluster: 0.55, bottom: 0.15, central: 0.2, top: 0.1}
