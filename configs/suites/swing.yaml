# Swinging targets and wind gusts on a platform that shakes (3 mm at 1.2 Hz, the berries moving
# relative to the robot throughout the pick): the latency failures of stage 1 (Table 2, 3).
name: swing
seed: 106
episodes: 50
mix: {swing: 1.0}
shake_amplitude: 0.003
shake_hz: 1.2
