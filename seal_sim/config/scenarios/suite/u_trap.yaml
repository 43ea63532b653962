# U-trap: a full-height U open toward the start; the goal lies behind its bottom. The
# straight-line heuristic leads into the U: the front end must get out and around it.
name: u_trap
description: U-shaped trap open toward the start, goal behind it
time_limit: 30.0
map: {min: [0.0, -6.0, 0.0], max: [24.0, 6.0, 4.0]}
start: {position: [2.0, 0.0, 1.5]}
goals: [[19.0, 0.0, 1.5]]
obstacles:
  boxes:
    - {min: [12.0, -3.0, 0.0], max: [12.4, 3.0, 4.0]}   # bottom of the U
    - {min: [7.0, -3.0, 0.0], max: [12.4, -2.6, 4.0]}   # arms
    - {min: [7.0, 2.6, 0.0], max: [12.4, 3.0, 4.0]}
wind: {mean: [0.0, 0.0, 0.0], sigma2: 0.1, tau: 1.0}
