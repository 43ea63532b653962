# Narrow slot at the clearance limit, calm air: a full-height wall across the whole map with
# one 1.20 m slot (y 0.9 .. 2.1). The planner needs 2 (r_ego + d_s) = 1.10 m, so 5 cm are left
# on each side. (2.1 + 6) / 0.1 = 80.999...: the slot's face is a floating-point rounding case
# of the 0.1 m occupancy grid.
name: slot_calm
description: 1.20 m slot through a full-height wall, calm air
time_limit: 30.0
map: {min: [0.0, -6.0, 0.0], max: [24.0, 6.0, 4.0]}
start: {position: [2.0, 0.0, 1.5]}
goals: [[20.0, 0.0, 1.5]]
obstacles:
  boxes:
    - {min: [10.0, -6.0, 0.0], max: [10.6, 0.9, 4.0]}
    - {min: [10.0, 2.1, 0.0], max: [10.6, 6.0, 4.0]}
wind: {mean: [0.0, 0.0, 0.0], sigma2: 0.05, tau: 1.0}
