# Dense forest with Dryden gusts: a seeded random forest (0.1 obstacles per m^2) and a 4 m/s
# mean wind across the path with MIL-F-8785C (Dryden) turbulence, sigma^2 = 1 m^2/s^2.
name: forest_dryden
description: dense random forest, 4 m/s crosswind with Dryden turbulence
time_limit: 40.0
map: {min: [0.0, -6.0, 0.0], max: [24.0, 6.0, 4.0]}
start: {position: [1.5, 0.0, 1.5]}
goals: [[22.5, 0.0, 1.5]]
obstacles:
  random:
    seed: 3
    region_min: [4.0, -5.0]
    region_max: [20.0, 5.0]
    density: 0.1
    box_fraction: 0.3
    radius: [0.3, 0.5]
    box_size: [0.6, 1.2]
    height: [4.0, 4.0]
    min_gap: 1.4
    keep_clear: 1.5
wind:
  mean: [0.0, 4.0, 0.0]
  model: dryden
  sigma2: 1.0
  dryden: {airspeed: 5.0, altitude: 3.0}
