# The CI gate: a handful of oracle episodes per method on mixed scenes (every kind but swing).
name: smoke
seed: 7
episodes: 6
mix: {isolated: 0.2, bottom: 0.2, central: 0.2, top: 0.2, cluster: 0.2}
