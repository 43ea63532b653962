# Crossing movers: three full-height columns going back and forth across the path at
# 0.8-1.2 m/s, timed so that a straight flight at 2-2.5 m/s meets each of them.
name: crossing_movers
description: three columns crossing the flight path
time_limit: 30.0
map: {min: [0.0, -6.0, 0.0], max: [24.0, 6.0, 4.0]}
start: {position: [2.0, 0.0, 1.5]}
goals: [[21.0, 0.0, 1.5]]
obstacles:
  moving:
    - {waypoints: [[7.0, -5.0], [7.0, 5.0]], speed: 1.0, radius: 0.35, z_min: 0.0, z_max: 4.0, phase: 2.8, id: 1}
    - {waypoints: [[12.0, 5.0], [12.0, -5.0]], speed: 1.2, radius: 0.35, z_min: 0.0, z_max: 4.0, phase: 0.4, id: 2}
    - {waypoints: [[17.0, -5.0], [17.0, 5.0]], speed: 0.8, radius: 0.35, z_min: 0.0, z_max: 4.0, phase: 0.0, id: 3}
wind: {mean: [0.0, 0.0, 0.0], sigma2: 0.1, tau: 1.0}
