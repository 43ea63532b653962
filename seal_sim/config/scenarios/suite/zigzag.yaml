# Multi-goal zig-zag: four goals visited in order, alternating sides of a row of columns.
name: zigzag
description: four goals in a zig-zag between columns
time_limit: 45.0
map: {min: [0.0, -6.0, 0.0], max: [24.0, 6.0, 4.0]}
start: {position: [2.0, 0.0, 1.5]}
goals: [[7.0, 3.5, 1.5], [11.0, -3.5, 1.8], [15.0, 3.5, 1.2], [21.0, 0.0, 1.5]]
obstacles:
  cylinders:
    - {center: [5.0, 1.0], radius: 0.5}
    - {center: [9.0, 0.0], radius: 0.6}
    - {center: [13.0, 0.0], radius: 0.6}
    - {center: [17.5, 1.5], radius: 0.5}
  boxes:
    - {min: [9.0, 3.0, 0.0], max: [10.0, 6.0, 4.0]}
    - {min: [13.0, -6.0, 0.0], max: [14.0, -3.0, 4.0]}
wind: {mean: [1.5, 0.0, 0.0], sigma2: 0.3, tau: 1.0}
