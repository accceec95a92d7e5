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
torque_controller:
  # Clip each foot's joints on the lower of its measured normal force and the one the command
  # will leave (README, the fall boundary). Without it the chain broke the physical criterion by a
  # centre of pressure past a sole for 1 ms, 3 ms into a constant push: its first constant gains
  # jumped the knees' and hips' efforts, which unloaded both feet by 9 % within the period, while
  # the ankles sat at their clip on the load measured before (16 N forward at the head: ankle
  # 23.1 N m against a sole that then carried 22.3 N m).
  predict_foot_load: true
