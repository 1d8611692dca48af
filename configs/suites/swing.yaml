# Swinging targets and wind gusts (the latency failures of stage 1, Table 2 reason 3).
name: swing
seed: 106
episodes: 50
mix: {swing: 1.0}
