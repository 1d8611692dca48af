# The CI gate: a handful of oracle episodes per method on mixed scenes.
name: smoke
seed: 7
episodes: 4
mix: {isolated: 0.25, bottom: 0.25, central: 0.25, cluster: 0.25}
