# Long wall: a full-height wall across most of the corridor, the way round at its +y end.
# The straight line is blocked; a local-horizon planner deadlocks in front of the wall.
name: long_wall
description: full-height wall across the flight path, a 2.5 m gap at one end
time_limit: 30.0
map: {min: [0.0, -6.0, 0.0], max: [24.0, 6.0, 4.0]}
start: {position: [2.0, -2.0, 1.5]}
goals: [[20.0, -2.0, 1.5]]
obstacles:
  boxes:
    - {min: [10.0, -6.0, 0.0], max: [10.5, 3.5, 4.0]}
wind: {mean: [0.0, 0.0, 0.0], sigma2: 0.1, tau: 1.0}
