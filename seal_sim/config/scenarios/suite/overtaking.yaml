# Overtaking mover: a full-height column ahead of the vehicle going the same way at 0.6 m/s,
# on the straight start-goal line; the vehicle has to pass it.
name: overtaking
description: slow column ahead on the path, same direction
time_limit: 30.0
map: {min: [0.0, -6.0, 0.0], max: [24.0, 6.0, 4.0]}
start: {position: [2.0, 0.0, 1.5]}
goals: [[21.0, 0.0, 1.5]]
obstacles:
  moving:
    - {waypoints: [[5.0, 0.0], [23.5, 0.0]], speed: 0.6, radius: 0.4, z_min: 0.0, z_max: 4.0, id: 1}
wind: {mean: [0.0, 0.0, 0.0], sigma2: 0.05, tau: 1.0}
