# Goal near a wall in wind: the goal is 0.62 m from a long wall (the acceptance limit is
# r_ego + d_s = 0.55 m) and 5.5 m/s of wind blows toward the wall. The FRS clearance under
# that estimate (0.6-0.9 m) does not fit at the goal: the planner must say so and fly with the
# largest clearance that fits there.
name: goal_near_wall_wind
description: goal 0.62 m from a wall, 5.5 m/s wind toward the wall
time_limit: 30.0
map: {min: [0.0, -6.0, 0.0], max: [24.0, 6.0, 4.0]}
start: {position: [2.0, 0.0, 1.5]}
goals: [[18.0, 2.38, 1.5]]
obstacles:
  boxes:
    - {min: [5.0, 3.0, 0.0], max: [22.0, 6.0, 4.0]}
wind: {mean: [0.0, 5.5, 0.0], sigma2: 1.0, tau: 1.0}
