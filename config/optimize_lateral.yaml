# How the shipped lateral gain tables are made:
#   balance-optimize config/optimize_lateral.yaml
# Paths are relative to this file. "head" in a height list stands for the head height (1.314 m).
# Timing (T = 1 ms control and cost step, 1 ms physics) and the cost weights (Q = I14,
# R1 = 0.02 I5 on torques, R2 = 0.02 I2 on knee-force errors) come from the model file.
model:
  file: models/lateral.yaml

# Rollouts with both feet welded; the feet's pull, slip and centre-of-pressure excess are penalised
# (foot_penalty), and each optimised entry is judged on the simulation where feet lift and land.
rollout:
  horizon: 3.0
  limit_penalty: 1.0e+4     # x T x (rad or m beyond a joint limit)^2
  foot_penalty: 1.0e+3      # x dt x (N or Nm beyond foot_margin x a physical-foot bound)^2
  foot_margin: 0.9          # penalise from 90 % of the sole and the friction cone: the verdict is strict
  cop_margin: 0.95          # each ankle clipped to 0.95 x its sole half-width x its measured load

optimizer:
  gain_bound_factor: 10.0   # |K| <= 10 x the upright LQR's largest gain of its effort row and block
  smoothness_weight: 1.0e-4
  max_iterations: 15
  tolerance: 1.0e-9
  trust_radius: 0.2
  trust_rounds: 6
  trust_growth: 1.5
  trust_shrink: 0.4
  min_trust_radius: 0.005
  stall_tolerance: 1.0e-6
  constant_initial_states: 5
  seed_torque_scales: []

# Heights: the head, the middle of the torso and the pelvis (0.661 m), all on the mirror plane, so
# each push to the left is the mirror image of one to the right and only the right-hand rows are
# optimised (a push lower down would land on one leg and break the symmetry). Directions: +pi/2
# pushes to the right (-y), -pi/2 to the left.
tables:
  - kind: impulse
    output: ../gain_tables/lateral_impulse.json
    sizes: [0, 2, 4, 6, 8, 10, 12]
    heights: [0.661, 1.0, head]
    directions: [-1.5707963267948966, 1.5707963267948966]
  - kind: constant
    output: ../gain_tables/lateral_constant.json
    sizes: [0, 10, 20, 30, 40, 50, 60]
    heights: [0.661, 1.0, head]
    directions: [-1.5707963267948966, 1.5707963267948966]

workers: 2
