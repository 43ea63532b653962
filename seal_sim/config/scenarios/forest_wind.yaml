# Table I-style planning comparison: a seeded random map of boxes and cylinders with a
# wind zone covering the whole map along +y (mean set per condition, e.g.
# overrides {"wind.mean": [0, 6.5, 0]}), sigma^2 = 1 m^2/s^2. The map depends only on
# obstacles.random.seed; trials vary the run seed (turbulence, noise). Schema: seal_sim/README.md.
name: forest_wind
description: random forest of boxes and cylinders, wind along +y over the whole map
seed: 0
time_limit: 60.0
dt: 0.01
map:
  min: [0.0, -8.0, 0.0]
  max: [30.0, 8.0, 4.0]
start:
  position: [1.5, 0.0, 1.5]
  yaw: 0.0
goals:
  - [28.5, 0.0, 1.5]
goal_tolerance: 0.5
obstacles:
  random:
    seed: 1
    region_min: [4.0, -7.0]       # [m] (x, y)
    region_max: [26.0, 7.0]
    density: 0.06                 # [1/m^2] -> about 18 obstacles
    box_fraction: 0.35
    radius: [0.3, 0.6]            # [m] cylinder radius range
    box_size: [0.6, 1.5]          # [m] box side range
    height: [3.5, 4.0]            # [m]
    min_gap: 1.2                  # [m] free gap between obstacles
    keep_clear: 1.5               # [m] around start and goal
wind:
  mean: [0.0, 5.0, 0.0]           # [m/s] Table I: 3.5 / 5 / 6.5 along +y
  model: gauss_markov
  sigma2: 1.0                     # [m^2/s^2]
  tau: 1.0                        # [s]
stop_on_collision: true
stop_at_goal: true
