# Node parameter values measured for the 3-D model (config/models/3d.yaml), beyond what its
# model file gives. Read by balance_ros.core.parameters.model_tuning: the generated parameter
# file (balance-params: config/3d.yaml) and the offline chain both take them.
model: 3d
gain_scheduler:
  # A push at most this strong (N, force estimate) is scheduled on the constant table while it
  # runs unclassified. The estimate reads a force step at 1.27 x its size in its first sample
  # (the Kalman filter's random-walk model extrapolates), so 38 N serves constant pushes to about
  # 30 N and impulses to about 3 N·s. Measured with `python benchmarks/recovery.py --model 3d
  # --columns suite` (2026-12-24, README, the fall boundary), the largest head constant push the
  # suite recovers over the directions 0, π/8, ..., π, and (at 38 and 60 N) one head impulse of
  # every size from 2.5 to 4.5 N·s by 0.1 in those directions:
  # - at 38 N: 28, 29, 29, 29, 29, 29, 29, 29, 29 N, and no impulse falls;
  # - at 42 N: 28, 32, 33, 33, 30, 33, 32, 31, 33 N, but a 3.25 N·s impulse falls at π/2;
  # - at 60 N: 28, 32, 42, 44, 30, 34, 32, 31, 34 N, but impulses from 3.1 N·s at π/2 and from
  #   3.5 N·s at 5π/8 up to 4.5 N·s fall, below the bisection's 8.0 and 8.25 N·s there: 0.1 s on
  #   the constant table at their force, whose lean slips the left foot within 10 ms. 3.0 N·s
  #   holds at π/2 (its first estimate 38.0 N), so the gate is 38 N;
  # - at 30 N (and the clip's earlier 2 passes): 21 to 23 N. A push over 23.6 N passed the gate in
  #   its first sample and ran for 0.15 s on the impulse table with an upright target, and an
  #   ankle pitch then left its limit (24 N forward: 0.53 s into the push).
  # The impulse row was the same at all four (8.0 to 12.25 N·s). On the clip on the measured
  # load, 0, 20 and 30 N gave 11 to 22 N.
  running_constant_force: 38.0
torque_controller:
  # Clip each foot's joints on the lower of its measured normal force and the one the command
  # will leave (README, the fall boundary). Without it the chain broke the physical criterion by a
  # centre of pressure past a sole for 1 ms, 3 ms into a constant push: its first constant gains
  # jumped the knees' and hips' efforts, which unloaded both feet by 9 % within the period, while
  # the ankles sat at their clip on the load measured before (16 N forward at the head: ankle
  # 23.1 N m against a sole that then carried 22.3 N m).
  predict_foot_load: true
