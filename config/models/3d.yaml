# The 3-D thirteen-joint model (paper section IV, shared/models.md) as a contact model.
# Read by balance_ros.core.model.spec.load_spec; paths are relative to this file.
# The URDF is rooted at the pelvis; the floating base (x, y, z, then yaw, pitch, roll) carries
# it, and the two feet are unilateral contacts: a foot lifts when its normal force would turn
# negative and lands with a rigid impact. With both feet down the legs close a chain: 6 base +
# 13 joint degrees of freedom less two 6-D welds leave 7.
name: 3d
urdf: ../../urdf/humanoid3d.urdf
base:
  origin: [0.0, 0.0, 0.6576977532487751]  # the pelvis at q = 0 (the stance): 2 x 0.3305 cos 0.1 m
  joints:
    - {name: base_x, type: prismatic, axis: [1, 0, 0]}
    - {name: base_y, type: prismatic, axis: [0, 1, 0]}
    - {name: base_z, type: prismatic, axis: [0, 0, 1]}
    - {name: base_yaw, type: revolute, axis: [0, 0, 1]}
    - {name: base_pitch, type: revolute, axis: [0, 1, 0]}
    - {name: base_roll, type: revolute, axis: [1, 0, 0]}
contacts:
  - {name: left_foot, frame: left_foot, half_length: 0.10, half_width: 0.05, friction: 1.0, unilateral: true}
  - {name: right_foot, frame: right_foot, half_length: 0.10, half_width: 0.05, friction: 1.0, unilateral: true}
# State order: the left leg from the foot up, the waist, the right leg from the hip down (the
# lateral model's order).
joints: [left_ankle_roll, left_ankle_pitch, left_ankle_yaw, left_knee, left_hip_roll,
         left_hip_pitch, waist, right_hip_pitch, right_hip_roll, right_knee, right_ankle_yaw,
         right_ankle_pitch, right_ankle_roll]
springs: {}
# The model is its own mirror image across the x-z plane (left <-> right): with the legs' mirrored
# roll and yaw axes a joint maps to its twin with the same sign, except the waist, whose roll
# flips. A push of direction a mirrors to -a.
mirror:
  pairs: {left_ankle_roll: right_ankle_roll, left_ankle_pitch: right_ankle_pitch,
          left_ankle_yaw: right_ankle_yaw, left_knee: right_knee, left_hip_roll: right_hip_roll,
          left_hip_pitch: right_hip_pitch, waist: waist}
  flip: [waist]
# With the knees bent no posture holds a constant push at zero torque (the paper's lean): the
# lean is the statically feasible posture (every foot's wrench within the physical criterion,
# every effort within its limit, every joint 0.1 rad inside its limits) whose efforts differ
# least from the standing ones (the lean holding the standing efforts, while that is feasible).
lean: least_effort_change
push:
  frame: head
  contact: left_foot
  heights: [1.0, head]             # the torso (above the hip at 0.658 m) and the head
control:
  period: 0.001
  physics_dt: 0.001
cost:                              # Q = I26, R = 0.02 I13
  state_weight: [1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1]
  effort_weight: [0.02, 0.02, 0.02, 0.02, 0.02, 0.02, 0.02, 0.02, 0.02, 0.02, 0.02, 0.02, 0.02]
