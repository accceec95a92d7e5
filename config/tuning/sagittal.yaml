# Node parameter values measured for the sagittal model (config/models/sagittal.yaml), beyond
# what its model file gives. Read by balance_ros.core.parameters.model_tuning: the generated
# parameter file (balance-params: config/sagittal.yaml) and the offline chain both take them.
model: sagittal
gain_scheduler:
  # A push at most this strong (N, force estimate) is scheduled on the constant table while it
  # runs unclassified. Chosen by sweeping it against the suite column of
  # `python benchmarks/recovery.py` on gain_tables/sagittal_*.json (README, "the ambiguous
  # 0.15 s"): 30 N holds constant pushes to 29 N, 40 N to 31 / 31.5 N with every impulse as
  # before, 45 N and above lose 3.5 N·s impulses (35 N for 0.1 s on constant gains) and gain no
  # constant push (32-34 N fail on those gains).
  running_constant_force: 40.0
