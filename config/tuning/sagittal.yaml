# Node parameter values measured for the sagittal model (config/models/sagittal.yaml), beyond
# what its model file gives. Read by balance_ros.core.parameters.model_tuning: the generated
# parameter file (balance-params: config/sagittal.yaml) and the offline chain both take them.
model: sagittal
gain_scheduler:
  # A push at most this strong (N, force estimate) is scheduled on the constant table while it
  # runs unclassified: one gate for both directions. Chosen by sweeping it against the suite column of
  # `python benchmarks/recovery.py` on gain_tables/sagittal_*.json (README, "the ambiguous
  # 0.15 s"): 30 N holds constant pushes to 29 N, 40 N to 31 / 31.5 N with every impulse as
  # before, 45 N and above lose 3.5 N·s impulses (35 N for 0.1 s on constant gains) and gain no
  # constant push (32-34 N fail on those gains).
  running_constant_force: [40.0]
  # After a constant push ends, move from its last schedule to the no-push one over this time
  # (s). Measured on bags/constant_series and single head pushes held 3 s, then released
  # (closed-loop chain, shipped tables): at once, every release from 18 N put the centre of
  # pressure past the toe for a period (by 1.6, 6.2 and 12.0 % of the sole's bound 40 ms after
  # the bag's 20, 25 and 30 N releases: the no-push gains' hip torque swings within the period);
  # over 0.1 s (and 0.3 s), no release of 6-28 N did, both ways.
  release_blend: 0.1
# Measured for noisy joint readings: a robot profile's sensors take these after the nodes' own
# rules for them (parameters.sensor_node_settings; the rule for the scheduler sets no gate).
noisy_readings:
  gain_scheduler:
    # The gate for noisy readings, whose filtered force rises over 40-50 ms and releases an
    # impulse 0.16-0.18 s after it is seen (so a push is classified constant only 0.25 s after
    # it is seen). Chosen by every single head push from standing under
    # config/profiles/realistic.yaml on gain_tables/sagittal_delay1_*.json (README, "a noisy
    # running gate"): with no gate constant pushes held to 17 / 18 N (forward / backward); 25 N
    # holds them to 20 N, 30 and 35 N to 24 N both ways (35 N: 25 N backward), with the impulses
    # forward as with none; 30 N keeps more of the impulses backward by the physical criterion.
    running_constant_force: [30.0]
