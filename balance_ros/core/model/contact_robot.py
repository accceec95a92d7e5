"""
Robots that stand on contacts: a URDF on an unactuated base, held up by its feet.

:func:`load_robot` turns a model file (:mod:`balance_ros.core.model.spec`) into a
:class:`ContactRobot`: the Pinocchio model of the base joints followed by the URDF, the
controlled joints in the file's order (their position and velocity indices, limits from the
URDF), the passive spring-dampers as per-velocity arrays, and the feet.  A contact phase is
the set of feet on the ground (:data:`Phase`), as in crocoddyl's biped examples: code never
names a foot or assumes how many there are.

The controller state is x = (controlled joint positions, their velocities) in the file's joint
order; the full state is Pinocchio's (q, v) including the base.
"""

from __future__ import annotations

from dataclasses import dataclass
import functools
import math
from pathlib import Path

from balance_ros.core.errors import ModelError
from balance_ros.core.model.robot import file_checksum, FootLimits, GRAVITY, PushPoint
from balance_ros.core.model.spec import ContactSpec, load_spec, ModelSpec
import numpy as np
import pinocchio as pin

Phase = frozenset[str]
"""A contact phase: the names of the feet on the ground."""

_BASE_JOINT_MODELS = {
    'prismatic': pin.JointModelPrismaticUnaligned, 'revolute': pin.JointModelRevoluteUnaligned
}


@dataclass(frozen=True)
class Contact:
    """A foot of a loaded robot: its model-file entry and where its frame sits on the model."""

    spec: ContactSpec
    frame_id: int
    joint_id: int
    placement: pin.SE3

    @property
    def name(self) -> str:
        """Return the contact's name, a member of a :data:`Phase`."""
        return self.spec.name

    @property
    def limits(self) -> FootLimits:
        """Friction coefficient and sole half-extents, for the physical criterion."""
        return FootLimits(self.spec.friction, self.spec.half_length, self.spec.half_width)


@dataclass(frozen=True)
class _Segment:
    """
    A straight piece of the push chain at upright.

    The body of ``joint_id`` from world point ``low`` to ``high`` (3,), ``low`` the lower end.
    """

    joint_id: int
    low: np.ndarray
    high: np.ndarray


def _read_only(array: np.ndarray) -> np.ndarray:
    """Return the array, no longer writeable (a cached model property callers must not change)."""
    array.flags.writeable = False
    return array


@dataclass(frozen=True, eq=False)
class ContactRobot:
    """A model file loaded: Pinocchio model with its base, controlled joints, springs and feet."""

    spec: ModelSpec
    pin_model: pin.Model
    checksum: str
    spec_checksum: str
    joint_names: tuple[str, ...]
    q_index: np.ndarray
    v_index: np.ndarray
    position_lower: np.ndarray
    position_upper: np.ndarray
    effort_limit: np.ndarray
    stiffness: np.ndarray
    damping: np.ndarray
    """Passive spring stiffness and damping (nu,) of the controlled joints (0 where none)."""
    contacts: tuple[Contact, ...]
    q_neutral: np.ndarray

    @property
    def name(self) -> str:
        """Return the model's name, from the model file."""
        return self.spec.name

    @property
    def nq(self) -> int:
        """Size of the full configuration (base included)."""
        return self.pin_model.nq

    @property
    def nv(self) -> int:
        """Size of the full velocity (base included)."""
        return self.pin_model.nv

    @property
    def nu(self) -> int:
        """Return the number of controlled joints (efforts)."""
        return len(self.joint_names)

    @property
    def nx(self) -> int:
        """Size of the controller state: positions then velocities of the controlled joints."""
        return 2 * self.nu

    @property
    def state_names(self) -> tuple[str, ...]:
        """Return controller state order: every joint's position, then every joint's velocity."""
        return tuple(f'{j}.position' for j in self.joint_names) + tuple(f'{j}.velocity'
                                                                        for j in self.joint_names)

    @functools.cached_property
    def prismatic(self) -> np.ndarray:
        """
        (nu,) bool, read-only: which controlled joints are prismatic.

        (m, m/s, N) rather than revolute (rad, rad/s, N·m).
        """
        pm = self.pin_model
        return _read_only(np.array(['Prismatic' in pm.joints[pm.getJointId(name)].shortname()
                                    for name in self.joint_names]))

    @functools.cached_property
    def base_index(self) -> np.ndarray:
        """
        Return configuration (= velocity) indices, read-only.

        Of the unactuated base joints (one degree of freedom each); computed once (the dynamics use
        it every step).
        """
        return _read_only(np.array([self.pin_model.joints[self.pin_model.getJointId(j.name)].idx_v
                                    for j in self.spec.base_joints], dtype=int))

    @property
    def sole_origin(self) -> np.ndarray:
        """
        Return the sole origin (3,, world).

        The midpoint of the feet's sole centres at upright, on the ground.

        A push request's moment is taken about this point (docs/nodes.md), and push heights are
        heights above the ground under it: a push (size, height h, direction) is the force F at
        the line through ``sole_origin + (0, 0, h)`` along F.
        """
        data = self.pin_model.createData()
        pin.framesForwardKinematics(self.pin_model, data, self.q_neutral)
        centres = np.array([data.oMf[c.frame_id].translation for c in self.contacts])
        origin = centres.mean(axis=0)
        origin[2] = 0.0
        return origin

    @property
    def all_contacts(self) -> Phase:
        """Return the phase with every foot on the ground (the standing phase)."""
        return frozenset(c.name for c in self.contacts)

    @property
    def total_mass(self) -> float:
        """Total mass (kg)."""
        return float(pin.computeTotalMass(self.pin_model))

    @property
    def weight(self) -> float:
        """Body weight, in N."""
        return self.total_mass * GRAVITY

    def contact(self, name: str) -> Contact:
        """Return the contact of a name; ModelError when there is none."""
        for contact in self.contacts:
            if contact.name == name:
                return contact
        raise ModelError(
            f'{self.spec.path}: no contact named {name!r} (have {sorted(self.all_contacts)})')

    def actuation(self, efforts: np.ndarray) -> np.ndarray:
        """Generalised force (nv,) of efforts (nu,) on the controlled joints; zero on the base."""
        tau = np.zeros(self.nv)
        tau[self.v_index] = efforts
        return tau

    def passive_efforts(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Spring-damper forces (nu,) on the controlled joints at a full state: −k·q − c·q̇."""
        return -self.stiffness * q[self.q_index] - self.damping * v[self.v_index]

    def foot_levers(self) -> np.ndarray:
        """
        Tipping lever (n_feet × nu, m) of each controlled joint on each foot.

        A foot's joints are the controlled joints whose torque reaches its sole: its own joint,
        those hanging from it, and those above it joined to it through massless links only (the
        3-D model's ankle pitch and yaw).  Each gets :func:`tipping_lever` of its axis in the foot
        frame; 0 where a joint does not act on the foot.
        """
        pm = self.pin_model
        data = pm.createData()
        pin.forwardKinematics(pm, data, self.q_neutral)
        pin.updateFramePlacements(pm, data)
        levers = np.zeros((len(self.contacts), self.nu))
        for c, contact in enumerate(self.contacts):
            foot_rotation = data.oMf[contact.frame_id].rotation
            reaching = self._joints_reaching(contact.joint_id)
            for j, name in enumerate(self.joint_names):
                joint_id = pm.getJointId(name)
                if joint_id not in reaching and pm.parents[joint_id] != contact.joint_id:
                    continue
                joint = pm.joints[joint_id]
                jdata = joint.createData()
                joint.calc(jdata, np.zeros(joint.nq))
                axis = foot_rotation.T @ data.oMi[joint_id].rotation @ np.array(
                    jdata.S).reshape(6)[3:]
                levers[c, j] = tipping_lever(axis, contact.spec)
        return levers

    def _joints_reaching(self, foot_joint: int) -> set[int]:
        """Return the foot's joint and the joints above it, up to the first body with mass."""
        pm, reaching, joint = self.pin_model, {foot_joint}, foot_joint
        while joint > 0 and pm.inertias[pm.parents[joint]].mass == 0.0:
            joint = pm.parents[joint]
            reaching.add(joint)
        return reaching

    def controller_state(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Return controller state (nx,) of a full state (nq,), (nv,)."""
        return np.concatenate([q[self.q_index], v[self.v_index]])

    def full_configuration(self, joint_positions: np.ndarray) -> np.ndarray:
        """
        Full configuration (nq,) with the base.

        At its neutral pose and these joint positions (nu,).
        """
        q = self.q_neutral.copy()
        q[self.q_index] = joint_positions
        return q

    def frame_height(self, frame: str, q: np.ndarray | None = None) -> float:
        """Height (m) of a frame above the ground at q (default: upright)."""
        data = self.pin_model.createData()
        pin.framesForwardKinematics(self.pin_model, data, self.q_neutral if q is None else q)
        return float(data.oMf[self._frame_id(frame)].translation[2])

    def head_height(self) -> float:
        """Upright height (m) of the push frame."""
        return self.frame_height(self.spec.push_frame)

    def table_heights(self) -> tuple[float, ...]:
        """Return the model file's push heights (m), 'head' replaced by the head height."""
        return tuple(self.head_height() if h == 'head' else float(h)
                     for h in self.spec.push_heights)

    def push_point(self, height: float) -> PushPoint:
        """
        Return the body point at ``height``.

        On the push chain (from the push contact up to the push frame).

        The push acts on the highest body of the chain that reaches down to that height, at the
        point of the chain's centre line that sits at that height when upright.
        """
        top = self.head_height()
        if not (0.0 <= height <= top + 1e-9):
            raise ModelError(
                f'{self.spec.path}: push height {height:.4f} m is outside the body (0 to '
                f'{top:.4f} m)'
            )
        data = self.pin_model.createData()
        pin.forwardKinematics(self.pin_model, data, self.q_neutral)
        for segment in reversed(self._push_chain(data)):
            low, high = segment.low[2], segment.high[2]
            if high - low > 1e-12 and low <= height + 1e-12:
                world = segment.low + (min(height, high) - low) / (high - low) * (segment.high -
                                                                                  segment.low)
                local = np.asarray(data.oMi[segment.joint_id].actInv(world), dtype=float)
                return PushPoint(segment.joint_id, self._body_name(segment.joint_id), local,
                                 float(height))
        raise ModelError(
            f'{self.spec.path}: no body of the push chain reaches height {height:.4f} m')

    def push_chain_joints(self) -> tuple[str, ...]:
        """
        Return the controlled joints.

        On the push chain (from the push contact up to the push frame), in joint order: the lateral
        model's left leg and waist, the sagittal model's ankle and hip.
        """
        pm = self.pin_model

        def ancestors(joint: int) -> set[int]:
            chain = {joint}
            while joint > 0:
                joint = pm.parents[joint]
                chain.add(joint)
            return chain

        contact = self.contact(self.spec.push_contact).joint_id
        top = pm.frames[self._frame_id(self.spec.push_frame)].parentJoint
        path = ancestors(contact) ^ ancestors(
            top)  # the joints below the common body, on either side
        return tuple(name for name in self.joint_names if pm.getJointId(name) in path)

    def push_segments(self) -> tuple[tuple[int, float, float], ...]:
        """
        Return the bodies of the push chain with the upright heights they cover, bottom first.

        (joint id, lowest height, highest height) of every piece that rises (m).
        """
        data = self.pin_model.createData()
        pin.forwardKinematics(self.pin_model, data, self.q_neutral)
        return tuple((s.joint_id, float(s.low[2]), float(s.high[2]))
                     for s in self._push_chain(data) if s.high[2] - s.low[2] > 1e-9)

    def line_miss(self, point: PushPoint, force_world: np.ndarray) -> float:
        """
        Distance (m) of a body point at upright from the line of action of a push at its height.

        The line through ``sole_origin + (0, 0, height)`` along the horizontal force (3,).
        """
        data = self.pin_model.createData()
        pin.forwardKinematics(self.pin_model, data, self.q_neutral)
        offset = data.oMi[point.joint_id].act(
            point.local_point) - self.sole_origin - [0.0, 0.0, point.height]
        along = np.asarray(force_world, dtype=float) / np.linalg.norm(force_world)
        return float(np.linalg.norm(offset - (offset @ along) * along))

    def _push_chain(self, data: pin.Data) -> list[_Segment]:
        """Straight pieces from the push contact's sole up to the push frame, bottom first."""
        pm = self.pin_model
        contact = self.contact(self.spec.push_contact)
        top_frame = pm.frames[self._frame_id(self.spec.push_frame)]

        def ancestors(joint: int) -> list[int]:
            chain = [joint]
            while chain[-1] > 0:
                chain.append(pm.parents[chain[-1]])
            return chain

        up, down = ancestors(contact.joint_id), ancestors(top_frame.parentJoint)
        common = next(j for j in up if j in down)
        up = up[:up.index(common)]                    # contact side, from the foot upwards
        down = list(reversed(
            down[:down.index(common)]))  # head side, from the common body down to the head
        points = [np.asarray(data.oMi[contact.joint_id].act(contact.placement.translation))]
        bodies = []
        for joint in up:                              # leave each body through its own joint
            points.append(np.asarray(data.oMi[joint].translation))
            bodies.append(joint)
        for joint in down:  # the common body, then each body below the head
            points.append(np.asarray(data.oMi[joint].translation))
            bodies.append(pm.parents[joint])
        points.append(
            np.asarray(data.oMi[top_frame.parentJoint].act(top_frame.placement.translation)))
        bodies.append(top_frame.parentJoint)
        segments = []
        for joint, a, b in zip(bodies, points, points[1:]):
            low, high = (a, b) if a[2] <= b[2] else (b, a)
            segments.append(_Segment(joint, low, high))
        return segments

    def _frame_id(self, frame: str) -> int:
        if not self.pin_model.existFrame(frame):
            raise ModelError(f'{self.spec.path}: no frame named {frame!r} in {self.spec.urdf}')
        return self.pin_model.getFrameId(frame)

    def _body_name(self, joint_id: int) -> str:
        for frame in self.pin_model.frames:
            if frame.parentJoint == joint_id and frame.type == pin.FrameType.BODY:
                return frame.name
        return self.pin_model.names[joint_id]


def torsion_radius(half_length: float, half_width: float) -> float:
    """
    Return the torsional friction radius (m) of a sole rectangle under uniform pressure.

    The mean distance of its points from its centre: a foot pressed with normal force N starts
    to spin about its normal under a moment of friction × N × this radius.
    """
    a, b = half_length, half_width
    d = math.hypot(a, b)
    return (2 * a * b * d + a ** 3 * math.log((b + d) / a) + b ** 3 * math.log((a + d) / b)) / (
        6 * a * b)


def tipping_lever(axis: np.ndarray, sole: ContactSpec) -> float:
    """
    Lever (m) of a joint turning about ``axis`` (3,, unit, foot frame) on a sole.

    A moment about the sole's x axis tips it over its long edge (half-width), about y over its
    end (half-length), about its normal z it spins it against friction (friction × torsion
    radius); a skew axis sums its components' levers (a bound by the triangle inequality).
    """
    x, y, z = np.abs(np.asarray(axis, dtype=float))
    return float(x * sole.half_width + y * sole.half_length +
                 z * sole.friction * torsion_radius(sole.half_length, sole.half_width))


def _base_model(spec: ModelSpec) -> tuple[pin.Model, int]:
    """Return the base joints as a Pinocchio model and the frame its last joint carries."""
    base = pin.Model()
    parent = 0
    placement = pin.SE3(np.eye(3), np.array(spec.base_origin))
    for joint in spec.base_joints:
        parent = base.addJoint(parent, _BASE_JOINT_MODELS[joint.kind](*joint.axis), placement,
                               joint.name)
        base.appendBodyToJoint(parent, pin.Inertia.Zero(), pin.SE3.Identity())
        placement = pin.SE3.Identity()
    frame = base.addFrame(pin.Frame('base', parent, 0, placement, pin.FrameType.OP_FRAME))
    return base, frame


def load_robot(path: str | Path) -> ContactRobot:
    """Load and validate a model file and its URDF; errors name the file and the problem."""
    spec = load_spec(path)
    if not spec.urdf.is_file():
        raise ModelError(f'{spec.path}: URDF {spec.urdf} not found')
    try:
        urdf_model = pin.buildModelFromUrdf(str(spec.urdf))
    except (RuntimeError, ValueError) as exc:
        raise ModelError(f'{spec.urdf}: cannot parse URDF: {exc}') from exc
    if urdf_model.nq != urdf_model.nv or urdf_model.nq != urdf_model.njoints - 1:
        raise ModelError(f'{spec.urdf}: every joint must be a single revolute or prismatic joint')
    movable = set(urdf_model.names[1:])
    if set(spec.joints) != movable:
        raise ModelError(
            f"{spec.path}: joints {list(spec.joints)} must be exactly the URDF's movable joints "
            f'{sorted(movable)}')
    base, frame = _base_model(spec)
    model = pin.appendModel(base, urdf_model, frame, pin.SE3.Identity())
    model.name = urdf_model.name
    armature = np.array(model.armature)
    armature[: len(spec.base_joints)] = spec.base_armature
    model.armature = armature
    ids = [model.getJointId(name) for name in spec.joints]
    q_index = np.array([model.joints[j].idx_q for j in ids])
    v_index = np.array([model.joints[j].idx_v for j in ids])
    lower = np.array(model.lowerPositionLimit)[q_index]
    upper = np.array(model.upperPositionLimit)[q_index]
    effort = np.array(model.effortLimit)[v_index]
    for name, lo, hi, eff in zip(spec.joints, lower, upper, effort):
        if not (np.isfinite(lo) and np.isfinite(hi) and lo < hi):
            raise ModelError(
                f'{spec.urdf}: joint {name!r} needs finite position limits lower < upper')
        if not (np.isfinite(eff) and eff > 0):
            raise ModelError(f'{spec.urdf}: joint {name!r} needs a positive effort limit')
    stiffness, damping = np.zeros(len(spec.joints)), np.zeros(len(spec.joints))
    for spring in spec.springs:
        index = spec.joints.index(spring.joint)
        stiffness[index], damping[index] = spring.stiffness, spring.damping
    contacts = []
    for c in spec.contacts:
        if not model.existFrame(c.frame):
            raise ModelError(
                f'{spec.path}: contact {c.name!r}: no frame {c.frame!r} in {spec.urdf}')
        frame = model.frames[model.getFrameId(c.frame)]
        contacts.append(Contact(c, model.getFrameId(c.frame), frame.parentJoint, frame.placement))
    robot = ContactRobot(spec=spec, pin_model=model, checksum=file_checksum(spec.urdf),
                         spec_checksum=file_checksum(spec.path), joint_names=spec.joints,
                         q_index=q_index, v_index=v_index, position_lower=lower,
                         position_upper=upper, effort_limit=effort, stiffness=stiffness,
                         damping=damping, contacts=tuple(contacts),
                         q_neutral=np.array(pin.neutral(model)),
                         )
    robot.push_point(robot.head_height())  # validates the push frame and chain
    return robot
