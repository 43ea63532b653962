# Paper Fig. 1-like scene: a corridor with obstacles on both sides, a fan (wind zone) that
# pushes the vehicle toward the obstacles on the -y side, and a moving column (the paper's
# UGV, 0.8 m/s back and forth) crossing the straight path. Start and goal are 21 m apart:
# a 2 m/s flight reaches the goal in about 11-15 s. Schema: seal_sim/README.md.
name: default
description: corridor with obstacles, a fan wind zone pushing toward them, a moving cylinder crossing the path
seed: 0
time_limit: 40.0            # [s]
dt: 0.01                    # [s] simulator tick
map:
  min: [0.0, -5.0, 0.0]     # [m]
  max: [24.0, 5.0, 4.0]
start:
  position: [1.5, 0.0, 1.2] # [m]
  yaw: 0.0                  # [rad]
goals:
  - [22.5, 0.0, 1.2]        # [m]
goal_tolerance: 0.5         # [m]
obstacles:
  boxes:                    # [m] axis-aligned, min/max corners
    - {min: [0.0, -5.0, 0.0], max: [24.0, -4.6, 4.0]}    # corridor wall (-y)
    - {min: [0.0, 4.6, 0.0], max: [24.0, 5.0, 4.0]}      # corridor wall (+y)
    - {min: [5.0, -4.6, 0.0], max: [6.5, -1.2, 3.5]}
    - {min: [11.0, -4.6, 0.0], max: [12.5, -1.5, 3.5]}   # inside the fan zone, downwind
    - {min: [19.5, 1.0, 0.0], max: [20.5, 4.6, 3.5]}
  cylinders:
    - {center: [8.5, 1.8], radius: 0.5, z_min: 0.0, z_max: 4.0}
    - {center: [14.5, 2.2], radius: 0.45, z_min: 0.0, z_max: 4.0}
  moving:
    # crosses y = 0 going +y at t = 8.5 s, about when a 2 m/s flight gets to x = 17
    - {waypoints: [[17.0, -3.5], [17.0, 3.5]], speed: 0.8, radius: 0.35, z_min: 0.0, z_max: 2.5, phase: 10.7, id: 1}
wind:
  mean: [0.0, 0.0, 0.0]     # [m/s] no wind outside the fan
  model: gauss_markov
  sigma2: 0.1               # [m^2/s^2] per axis
  tau: 0.5                  # [s]
  zones:
    - {name: fan, min: [9.0, -4.6, 0.0], max: [14.0, 4.6, 4.0], velocity: [0.0, -3.8, 0.0], edge: 1.0}
stop_on_collision: true
stop_at_goal: true
