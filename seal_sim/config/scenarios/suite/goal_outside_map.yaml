# Goal outside the map: loading must fail with a clear error naming the file and the goal.
name: goal_outside_map
description: a goal beyond the map's max corner (a load error)
time_limit: 30.0
map: {min: [0.0, -6.0, 0.0], max: [24.0, 6.0, 4.0]}
start: {position: [2.0, 0.0, 1.5]}
goals: [[30.0, 0.0, 1.5]]
