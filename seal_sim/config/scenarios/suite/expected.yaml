# Expected outcome of every scene of the suite (`scripts/seal_experiment.py suite`), for both
# planners and every seed:
#   success     - every goal reached, no collision
#   fail_clean  - no collision, the planner refuses with `reason` within `max_time_s` of simulated time
#   load_error  - loading the scenario fails with a ValueError (bad input caught before flying)
long_wall: {expect: success}
u_trap: {expect: success}
slot_calm: {expect: success}
slot_wind: {expect: success}
forest_dryden: {expect: success}
crossing_movers: {expect: success}
head_on: {expect: success}
overtaking: {expect: success}
zigzag: {expect: success}
fly_over: {expect: success}
goal_near_wall_wind: {expect: success}
unreachable: {expect: fail_clean, reason: no_path, max_time_s: 2.0}
goal_outside_map: {expect: load_error}
