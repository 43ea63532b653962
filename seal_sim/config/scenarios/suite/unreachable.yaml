# Unreachable goal: the goal is inside a closed full-height room (walls 0.3 m thick, the map's
# ceiling is its roof). The planner must say "no path" at once and the episode must end.
name: unreachable
description: goal inside a closed room
time_limit: 30.0
map: {min: [0.0, -6.0, 0.0], max: [24.0, 6.0, 4.0]}
start: {position: [2.0, 0.0, 1.5]}
goals: [[20.0, 0.0, 1.5]]
obstacles:
  boxes:
    - {min: [17.0, -3.0, 0.0], max: [23.0, -2.7, 4.0]}
    - {min: [17.0, 2.7, 0.0], max: [23.0, 3.0, 4.0]}
    - {min: [17.0, -3.0, 0.0], max: [17.3, 3.0, 4.0]}
    - {min: [22.7, -3.0, 0.0], max: [23.0, 3.0, 4.0]}
wind: {mean: [0.0, 0.0, 0.0], sigma2: 0.05, tau: 1.0}
