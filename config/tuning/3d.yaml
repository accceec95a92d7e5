# Node parameter values measured for the 3-D model (config/models/3d.yaml), beyond what its
# model file gives. Read by balance_ros.core.parameters.model_tuning: the generated parameter
# file (balance-params: config/3d.yaml) and the offline chain both take them.
model: 3d
gain_scheduler:
  # A push at most this strong (N, force estimate) is scheduled on the constant table while it
  # runs unclassified: 16 gates for the directions 0, π/8, ..., 15π/8 (clockwise from forward;
  # the model is symmetric, so α and -α share one), linear between. The estimate reads a force
  # step at 1.27 x its size in its first sample (the Kalman filter's random-walk model
  # extrapolates), so a gate g serves constant pushes to about g / 1.27 and runs impulses to
  # about g / 12.7 N·s for their 0.1 s on the constant table at their force. Each direction's
  # gate is the highest of 38, 42 and 60 N under which no impulse falls, measured with `python
  # benchmarks/recovery.py --model 3d --columns suite` (2026-12-24, README, the fall boundary)
  # and one head impulse of every size from 2.5 to 4.5 N·s by 0.1 in the directions 0, π/8, ...,
  # π, which the bisection does not see. The largest head constant push the suite recovers over
  # those directions:
  # - one gate of 38 N: 28, 29, 29, 29, 29, 29, 29, 29, 29 N, and no impulse falls;
  # - 42 N: 28, 32, 33, 33, 30, 33, 32, 31, 33 N, but a 3.25 N·s impulse falls at π/2;
  # - 60 N: 28, 32, 42, 44, 30, 34, 32, 31, 34 N, but impulses from 3.1 N·s at π/2 and from
  #   3.5 N·s at 5π/8 up to 4.5 N·s fall, below the bisection's 8.0 and 8.25 N·s there: 0.1 s on
  #   the constant table at their force, whose lean slips the left foot within 10 ms (3.0 N·s
  #   holds at π/2: its first estimate 38.0 N);
  # - these gates: 28, 32, 42, 44, 29, 33, 32, 31, 34 N (16 min on 2 Dask workers), with every
  #   impulse from 2.5 to 4.7 N·s by 0.1 held also between the grid directions (7π/16, 9π/16,
  #   11π/16, 13π/32, 15π/32, 17π/32, 19π/32) and in the mirrored ones (-3π/8, -7π/16, -π/2,
  #   -5π/8, -11π/16);
  # - one gate of 30 N (and the clip's earlier 2 passes): 21 to 23 N. A push over 23.6 N passed
  #   the gate in its first sample and ran for 0.15 s on the impulse table with an upright
  #   target, and an ankle pitch then left its limit (24 N forward: 0.53 s into the push).
  # The impulse row was the same at all of them (8.0 to 12.25 N·s). On the clip on the measured
  # load, 0, 20 and 30 N gave 11 to 22 N.
  running_constant_force: [60.0, 60.0, 60.0, 60.0, 38.0, 42.0, 60.0, 60.0,
                           60.0, 60.0, 60.0, 42.0, 38.0, 60.0, 60.0, 60.0]
torque_controller:
  # Clip each foot's joints on the lower of its measured normal force and the one the command
  # will leave (README, the fall boundary). Without it the chain broke the physical criterion by a
  # centre of pressure past a sole for 1 ms, 3 ms into a constant push: its first constant gains
  # jumped the knees' and hips' efforts, which unloaded both feet by 9 % within the period, while
  # the ankles sat at their clip on the load measured before (16 N forward at the head: ankle
  # 23.1 N m against a sole that then carried 22.3 N m).
  predict_foot_load: true
