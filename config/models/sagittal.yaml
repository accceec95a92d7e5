# The sagittal two-link model (paper section II, shared/models.md) as a contact model.
# Read by balance_ros.core.model.spec.load_spec; paths are relative to this file.
# The URDF's root link is the foot; the planar floating base (x, z, pitch) carries it and the
# foot's contact holds it to the ground, so the model goes through the same constrained
# dynamics as the two-footed ones. The sagittal foot is bolted: it never lifts (bilateral),
# and the physical criterion judges whether a real foot would have held.
name: sagittal
urdf: ../../urdf/sagittal.urdf
base:
  origin: [0.0, 0.0, 0.0]          # where the URDF root link sits at q = 0 (m, world)
  joints:                          # unactuated joints carrying the root link, outermost first
    - {name: base_x, type: prismatic, axis: [1, 0, 0]}
    - {name: base_z, type: prismatic, axis: [0, 0, 1]}
    - {name: base_pitch, type: revolute, axis: [0, -1, 0]}
  # The foot is massless, so the base's pitch and the ankle would turn the same inertia: the
  # mass matrix would be singular. A unit armature on the base joints keeps it positive
  # definite; the bolted foot never moves, so it changes neither the motion nor the reactions.
  armature: 1.0
contacts:
  # The sole half-extent is the 50 Nm ankle cap over body weight (50 / (48.966 x 9.81) m, to full
  # precision), as the fixed-base sagittal code derives it (RobotModel.foot_limits): the per-foot
  # clip (law.foot_bounds, lever x normal force) is then the paper's 50 Nm x load.
  - {name: foot, frame: foot, half_length: 0.10408936730027529, half_width: 0.10408936730027529, friction: 1.0,
     unilateral: false}
joints: [ankle, hip]               # controlled joints, in effort and state order
springs: {}
push:
  frame: head                      # top of the push chain
  contact: foot                    # the chain runs from this contact up to the push frame
  heights: [0.5, 1.1, head]        # table heights (m; head = the push frame's upright height)
control:
  period: 0.01                     # T (s), also the cost step
  physics_dt: 0.001
cost:                              # sum of T (dx' Q dx + du' R du), paper eq. (3)
  state_weight: [1.0, 1.0, 1.0, 1.0]
  effort_weight: [0.02, 0.02]
