# Open space for the NMPC tracking ablation (paper Fig. 4/5): no obstacles, no goal; the
# experiment flies its own figure-eight reference and sets the wind with overrides, e.g.
# {"wind.mean": [0, 5.0, 0], "wind.sigma2": 1.0}. Schema: seal_sim/README.md.
name: figure8
description: open space, uniform mean wind plus turbulence (variance 1 m^2/s^2)
seed: 0
time_limit: 120.0
dt: 0.01
map:
  min: [-15.0, -15.0, 0.0]
  max: [15.0, 15.0, 8.0]
start:
  position: [0.0, 0.0, 2.0]
  yaw: 0.0
goals: []
wind:
  mean: [0.0, 1.5, 0.0]           # [m/s] paper range 1.5 .. 5
  model: gauss_markov
  sigma2: 1.0                     # [m^2/s^2] per axis
  tau: 1.0                        # [s]
stop_on_collision: true
stop_at_goal: false
