# Node parameter values measured for the 3-D model (config/models/3d.yaml), beyond what its
# model file gives. Read by balance_ros.core.parameters.model_tuning: the generated parameter
# file (balance-params: config/3d.yaml) and the offline chain both take them.
model: 3d
gain_scheduler:
  # A push at most this strong (N, force estimate) is scheduled on the constant table while it
  # runs unclassified. Measured with the suite column of `python benchmarks/recovery.py --model
  # 3d --columns suite` (2026-12-24, 13-18 min each; README, the fall boundary). The largest head
  # constant push recovered over the directions 0, π/8, ..., π: with no gate 12, 12, 11, 11, 11,
  # 12, 11, 11, 22 N; at 20 N 13, 12, 14, 12, 15, 13, 12, 13, 22 N; at 30 N 13, 12, 14, 12, 16,
  # 13, 12, 13, 23 N. Every impulse figure was the same at all three (9.75 to 10.5 N·s). Higher
  # values were not tried.
  running_constant_force: 30.0
