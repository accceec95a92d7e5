# How the 3-D gain tables are made:
#   balance-optimize config/optimize_3d.yaml
# Paths are relative to this file. "head" in a height list stands for the head height (1.311 m).
# Timing (T = 1 ms control and cost step, 1 ms physics) and the cost weights (Q = I26,
# R = 0.02 I13) come from the model file.
model:
  file: models/3d.yaml

# Rollouts with both feet welded; the feet's pull, slip and centre-of-pressure excess are penalised
# (foot_penalty), and each optimised entry is judged on the simulation where feet lift and land.
rollout:
  horizon: 4.0              # the upright LQR's 6 N.s forward impulse is still drifting at 3 s (0.015 > 0.01)
  limit_penalty: 1.0e+4     # x T x (rad or m beyond a joint limit)^2
  foot_penalty: 1.0e+3      # x dt x (N or Nm beyond foot_margin x a physical-foot bound)^2
  foot_margin: 0.9          # penalise from 90 % of the sole and the friction cone: the verdict is strict
  cop_margin: 0.95          # each ankle clipped to 0.95 x its sole half-width x its measured load

# A much smaller budget than the lateral model's (15 iterations x 6 trust rounds, 5 starts per
# constant push): one objective and gradient of these 338 gains costs 1.0-1.4 s per start on this
# machine (4 s horizon), and the lateral budget took 5.5 min for one impulse entry, so it would
# take about 20 hours for these tables on 2 cores. Here: 8 iterations x 2 rounds, one start (the
# upright robot) per constant push, and impulses of 8 and 12 N.s (12 added on 2026-12-24: pushes
# past the 8 N.s entry held its gains, and at +-pi/8 fell above 8 N.s, where the upright LQR holds
# 10).
optimizer:
  gain_bound_factor: 10.0   # |K| <= 10 x the upright LQR's largest gain of its effort row and block
  smoothness_weight: 1.0e-4
  max_iterations: 8
  tolerance: 1.0e-9
  trust_radius: 0.2
  trust_rounds: 2
  trust_growth: 1.5
  trust_shrink: 0.4
  min_trust_radius: 0.005
  stall_tolerance: 1.0e-6
  constant_initial_states: 1
  seed_torque_scales: []

# Directions every pi/8 (16); heights the torso (1.0 m) and the head, both on the mirror plane, so
# each push with a leftward component (-pi < a < 0) is the mirror image of one at -a and only the
# nine directions 0 <= a <= pi are optimised.
tables:
  - kind: impulse
    output: ../gain_tables/3d_impulse.json
    sizes: [0, 8, 12]
    heights: [1.0, head]
    directions: [-2.748893571891069, -2.356194490192345, -1.9634954084936207, -1.5707963267948966,
                 -1.1780972450961724, -0.7853981633974483, -0.39269908169872414, 0.0,
                 0.39269908169872414, 0.7853981633974483, 1.1780972450961724, 1.5707963267948966,
                 1.9634954084936207, 2.356194490192345, 2.748893571891069, 3.141592653589793]
  - kind: constant
    output: ../gain_tables/3d_constant.json
    sizes: [0, 15, 30]
    heights: [1.0, head]
    directions: [-2.748893571891069, -2.356194490192345, -1.9634954084936207, -1.5707963267948966,
                 -1.1780972450961724, -0.7853981633974483, -0.39269908169872414, 0.0,
                 0.39269908169872414, 0.7853981633974483, 1.1780972450961724, 1.5707963267948966,
                 1.9634954084936207, 2.356194490192345, 2.748893571891069, 3.141592653589793]

workers: 2
