# Head-on mover: a full-height column coming straight down the flight path toward the vehicle
# at 1 m/s (the encounter is symmetric: the column's axis lies on the straight start-goal line).
# It starts beyond the planner's 4 s prediction; the vehicle has to step aside in time.
name: head_on
description: column moving along the path toward the vehicle
time_limit: 30.0
map: {min: [0.0, -6.0, 0.0], max: [24.0, 6.0, 4.0]}
start: {position: [2.0, 0.0, 1.5]}
goals: [[21.0, 0.0, 1.5]]
obstacles:
  moving:
    - {waypoints: [[23.5, 0.0], [0.5, 0.0]], speed: 1.0, radius: 0.4, z_min: 0.0, z_max: 4.0, id: 1}
wind: {mean: [0.0, 0.0, 0.0], sigma2: 0.05, tau: 1.0}
