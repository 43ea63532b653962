# Fly-over: a 1.8 m high wall across the whole map (no way round); the way is over it
# (the map's ceiling is 4.5 m).
name: fly_over
description: low wall across the whole map, fly over it
time_limit: 30.0
map: {min: [0.0, -6.0, 0.0], max: [24.0, 6.0, 4.5]}
start: {position: [2.0, 0.0, 1.2]}
goals: [[20.0, 0.0, 1.2]]
obstacles:
  boxes:
    - {min: [10.0, -6.0, 0.0], max: [11.0, 6.0, 1.8]}
wind: {mean: [0.0, 0.0, 0.0], sigma2: 0.1, tau: 1.0}
