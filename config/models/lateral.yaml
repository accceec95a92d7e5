# The lateral six-link model (paper section III, shared/models.md) as a contact model.
# Read by balance_ros.core.model.spec.load_spec; paths are relative to this file.
# The URDF is rooted at the pelvis; the planar floating base (y, z, roll) carries it, and the
# two feet are unilateral contacts: a foot lifts when its normal force would turn negative and
# lands with a rigid impact.
name: lateral
urdf: ../../urdf/lateral.urdf
base:
  origin: [0.0, 0.0, 0.661]        # the pelvis (hip height) at q = 0 (m, world)
  joints:
    - {name: base_y, type: prismatic, axis: [0, 1, 0]}
    - {name: base_z, type: prismatic, axis: [0, 0, 1]}
    - {name: base_roll, type: revolute, axis: [1, 0, 0]}
contacts:
  - {name: left_foot, frame: left_foot, half_length: 0.10, half_width: 0.05, friction: 1.0, unilateral: true}
  - {name: right_foot, frame: right_foot, half_length: 0.10, half_width: 0.05, friction: 1.0, unilateral: true}
# The paper's state order x = (theta1, d1, ..., d2, theta5): left leg up, waist, right leg down.
joints: [left_ankle, left_knee, left_hip, waist, right_hip, right_knee, right_ankle]
springs:                           # passive knee spring-dampers (N/m, N s/m), paper section III
  left_knee: {stiffness: 1.0e+4, damping: 5.0e+3}
  right_knee: {stiffness: 1.0e+4, damping: 5.0e+3}
# The model is its own mirror image across the x-z plane (left <-> right): with the legs' mirrored
# joint axes a joint maps to its twin with the same sign, except the waist, whose roll flips. A push
# of direction a mirrors to -a; gain tables use it to optimise one side and mirror the other.
mirror:
  pairs: {left_ankle: right_ankle, left_knee: right_knee, left_hip: right_hip, waist: waist}
  flip: [waist]
push:
  frame: head
  contact: left_foot
  heights: [0.5, 1.0, head]
control:
  period: 0.001
  physics_dt: 0.001
cost:                              # Q = I14, R1 = 0.02 I5 (torques), R2 = 0.02 I2 (knee forces)
  state_weight: [1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1]
  effort_weight: [0.02, 0.02, 0.02, 0.02, 0.02, 0.02, 0.02]
