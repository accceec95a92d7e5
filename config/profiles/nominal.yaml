# The ideal robot: every option of a robot profile off (the simulator without a profile).
# Read by balance_ros.core.dynamics.profile.load_profile; authored by hand like realistic.yaml.
name: nominal
description: The ideal robot of the model file, with perfect sensors and drives.
seed: 0
options:
  encoder_resolution_revolute: {value: 0, unit: rad, source: ideal}
  encoder_resolution_prismatic: {value: 0, unit: m, source: ideal}
  position_noise_revolute: {value: 0, unit: rad, source: ideal}
  position_noise_prismatic: {value: 0, unit: m, source: ideal}
  velocity_noise_revolute: {value: 0, unit: rad/s, source: ideal}
  velocity_noise_prismatic: {value: 0, unit: m/s, source: ideal}
  force_noise: {value: 0, unit: N, source: ideal}
  moment_noise: {value: 0, unit: N*m, source: ideal}
  force_bias: {value: 0, unit: N, source: ideal}
  moment_bias: {value: 0, unit: N*m, source: ideal}
  actuation_delay: {value: 0, unit: periods, source: ideal}
  torque_ripple: {value: 0, unit: fraction, source: ideal}
  model_error: {value: 0, unit: fraction, source: ideal}
  mass_error: {value: 0, unit: fraction, source: ideal}
