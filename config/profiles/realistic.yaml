# A realistic research humanoid, as options of the simulator and the offline chain (issue 9).
# Read by balance_ros.core.dynamics.profile.load_profile: every option of RobotProfile once, each
# with its value, its unit (checked against the option's) and where the value comes from.
# Authored by hand; a value changed here changes every run under this profile (nothing is
# generated from it). Revolute and prismatic joints (the lateral knees) have their own figures.
name: realistic
description: >-
  Joint encoders, velocity estimates and foot F/T sensors of a research humanoid, one control
  period of actuation delay, torque ripple, and link inertias off by up to 10 % from the model.
seed: 9
options:
  encoder_resolution_revolute:
    value: 4.7937e-05
    unit: rad
    source: >-
      17-bit absolute joint encoder, 2*pi / 2^17 rad; single-turn resolutions of 17 to 20 bits are
      offered by e.g. the RLS AksIM-2 off-axis absolute rotary encoder (datasheet); the 17-bit
      choice is the coarse end, assumed
  encoder_resolution_prismatic:
    value: 1.0e-06
    unit: m
    source: typical value, assumed (1 um, a linear encoder or a ball-screw actuator's motor encoder)
  position_noise_revolute:
    value: 4.7937e-05
    unit: rad
    source: typical value, assumed (one count of jitter of the 17-bit encoder above)
  position_noise_prismatic:
    value: 1.0e-06
    unit: m
    source: typical value, assumed (one count of the 1 um encoder above)
  velocity_noise_revolute:
    value: 0.02
    unit: rad/s
    source: >-
      derived, not measured: a finite difference of the 17-bit position at 1 kHz has a quantisation
      error of std 2*pi/2^17 * sqrt(2/12) / 1 ms = 0.0196 rad/s
  velocity_noise_prismatic:
    value: 0.0005
    unit: m/s
    source: "derived, not measured: 1 um * sqrt(2/12) / 1 ms = 0.0004 m/s, rounded up"
  force_noise:
    value: 0.25
    unit: N
    source: >-
      ATI Industrial Automation Mini45 F/T sensor datasheet (calibration SI-580-20): force
      resolution 1/4 N, taken as the noise std (assumed)
  moment_noise:
    value: 0.0053
    unit: N*m
    source: >-
      ATI Mini45 datasheet (SI-580-20): torque resolution 1/188 N*m, taken as the noise std (assumed)
  force_bias:
    value: 2.0
    unit: N
    source: typical value, assumed (offset left after taring, thermal drift over a run)
  moment_bias:
    value: 0.1
    unit: N*m
    source: typical value, assumed (offset left after taring, thermal drift over a run)
  actuation_delay:
    value: 1
    unit: periods
    source: >-
      issue 9: one control period between a command and its effect (one cycle of a fieldbus such as
      EtherCAT between the controller and the drives, assumed)
  torque_ripple:
    value: 0.02
    unit: fraction
    source: >-
      typical value, assumed (2 % of the torque, the order of cogging and commutation ripple of
      permanent-magnet drives; mechanisms reviewed by T. M. Jahns and W. L. Soong, Pulsating torque
      minimization techniques for permanent magnet AC motor drives - a review, IEEE Trans.
      Industrial Electronics 43(2), 1996); modelled as white noise, not as a function of position
  model_error:
    value: 0.1
    unit: fraction
    source: issue 9 (link masses, centres of mass and inertias off by up to 10 % from the model, as CAD models of real robots are)
  mass_error:
    value: 0
    unit: fraction
    source: >-
      not used here: this profile's model error is model_error's per-link draws; the signed error of
      every link's mass is the axis of the mass-error sweep (balance-report --mass-sweep)
