# Node parameter values measured for the 3-D model (config/models/3d.yaml), beyond what its
# model file gives. Read by balance_ros.core.parameters.model_tuning: the generated parameter
# file (balance-params: config/3d.yaml) and the offline chain both take them.
model: 3d
gain_scheduler:
  # A push at most this strong (N, force estimate) is scheduled on the constant table while it
  # runs unclassified. Measured with the suite column of `python benchmarks/recovery.py --model
  # 3d --columns suite` (2026-12-24, 18 min; README, the fall boundary): at 20 N the largest head
  # constant push recovered rose from 12, 12, 11, 11, 11, 12, 11, 11, 22 N to 13, 12, 14, 12, 15,
  # 13, 12, 13, 22 N over the directions 0, π/8, ..., π, every impulse figure unchanged (9.75 to
  # 10.5 N·s); no other value was tried.
  running_constant_force: 20.0
