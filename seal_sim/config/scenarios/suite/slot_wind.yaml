# Narrow slot in strong wind: a 1.30 m slot (y 0.9 .. 2.2) through a full-height wall, 6 m/s
# of wind across the path (+y, sigma^2 = 1). The FRS clearance under that estimate does not
# fit through the slot: SEAL must degrade to the largest clearance that fits (reported with
# the plan) instead of hovering until the bound dips.
name: slot_wind
description: 1.30 m slot through a full-height wall, 6 m/s crosswind
time_limit: 30.0
map: {min: [0.0, -6.0, 0.0], max: [24.0, 6.0, 4.0]}
start: {position: [2.0, 0.0, 1.5]}
goals: [[20.0, 0.0, 1.5]]
obstacles:
  boxes:
    - {min: [10.0, -6.0, 0.0], max: [10.6, 0.9, 4.0]}
    - {min: [10.0, 2.2, 0.0], max: [10.6, 6.0, 4.0]}
wind: {mean: [0.0, 6.0, 0.0], sigma2: 1.0, tau: 1.0}
