# The sagittal gain tables for drives that act one control period late (the realistic robot
# profile's actuation_delay), made by:
#   balance-optimize config/optimize_sagittal_delay1.yaml
# Everything else is as in config/optimize_sagittal.yaml.
# Paths are relative to this file. "head" in a height list stands for the head height (1.4918 m).
model:
  urdf: ../urdf/sagittal.urdf
  push_frame: head

# Rollouts: 1 ms semi-implicit Euler physics, torques held over each 10 ms control period,
# each acting one period after it was commanded.
# Cost per period T (x - x_d)' Q (x - x_d) + T tau' R tau with Q = I4, R = 0.02 I2 (paper II-B).
rollout:
  control_period: 0.01
  physics_dt: 0.001
  horizon: 4.0
  state_weight: [1.0, 1.0, 1.0, 1.0]
  torque_weight: [0.02, 0.02]
  limit_penalty: 1.0e4      # x T x (rad beyond a joint limit)^2
  foot_penalty: 1.0         # x dt x (N or Nm beyond a physical-foot bound)^2
  friction_coefficient: 1.0
  cop_margin: 0.95          # ankle clip = 50 Nm x measured load x this margin
  actuation_delay: 1        # control periods between a command and its effect

optimizer:
  gain_bound_factor: 10.0   # |K| <= 10 x the upright LQR's largest gain of its torque row and block
  smoothness_weight: 1.0e-4 # pull towards the previous size's optimum (scaled gains)
  max_iterations: 25        # SLSQP iterations per trust-region burst
  tolerance: 1.0e-9
  trust_radius: 0.2         # initial half-width of the trust box (scaled gains, bound = 1)
  trust_rounds: 10
  trust_growth: 1.5
  trust_shrink: 0.4
  min_trust_radius: 0.005
  stall_tolerance: 1.0e-6
  constant_initial_states: 5
  seed_torque_scales: [[1.0, 0.1]]  # extra LQR seed with a cheaper hip: the hip-strategy basin

tables:
  - kind: impulse
    output: ../gain_tables/sagittal_delay1_impulse.json
    sizes: [0, 0.5, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16]
    heights: [0.5, 1.1, head]
    directions: [0.0, 3.141592653589793]
  - kind: constant
    output: ../gain_tables/sagittal_delay1_constant.json
    sizes: [0, 2.5, 5, 10, 15, 20, 25, 30, 32.5, 35, 37.5, 40, 42.5, 45, 47.5, 50, 52.5, 55, 57.5, 60, 62.5, 65, 70]
    heights: [0.5, 1.1, head]
    directions: [0.0, 3.141592653589793]

workers: 2
