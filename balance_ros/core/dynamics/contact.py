"""
Contact dynamics: a robot on its feet, with lift-off and touchdown (Pinocchio).

Each foot on the ground is a 6-D weld of its frame to its ground placement (its *anchor*), a
``RigidConstraintModel`` solved by ``constraintDynamics`` with Baumgarte stabilisation and a
small proximal damping (``mu``): the welds of a planar model are rank deficient (12 rows of
rank 6 for two feet), which the proximal iterations resolve to the least-norm contact forces,
where ``mu = 0`` gives NaN.  ``constraintDynamics`` takes no external force, so the push
enters as J_pᵀ f in the generalised force, beside the efforts and the passive spring-dampers.

A unilateral foot leaves the ground when its normal force would turn negative: the most negative
one is dropped from the phase and the dynamics solved again.  A foot off the ground lands when its
sole centre comes down to the ground: a rigid, inelastic impact (``impulseDynamics`` with every
foot of the new phase) sets the velocity, and the foot is anchored where it landed, levelled on the
ground (a flat-foot landing: the sole's edges may dip while the foot is in the air; tipping about
an edge is not modelled, the physical criterion's centre-of-pressure check says when a real foot
would have tipped).  Positions are integrated on the configuration manifold (``pin.integrate``);
physics is semi-implicit Euler.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

from balance_ros.core.dynamics.rigid import GroundReaction
from balance_ros.core.errors import ModelError
from balance_ros.core.model.contact_robot import ContactRobot, Phase
from balance_ros.core.model.robot import PushPoint
import numpy as np
import pinocchio as pin

PROXIMAL_MU = 1e-8
"""Proximal damping of the contact solver (at least 1e-8: mu = 0 gives NaN on a planar weld)."""
PROXIMAL_ACCURACY = 1e-12
PROXIMAL_ITERATIONS = 20
BAUMGARTE_KP = 400.0
"""Baumgarte stiffness (1/s²) pulling a foot back onto its anchor."""
BAUMGARTE_KD = 40.0
"""Baumgarte damping (1/s): critically damped with BAUMGARTE_KP."""
PLACEMENT_TOLERANCE = 1e-12
"""Largest placement error (m, rad) of a foot put on its anchor by
:meth:`ContactDynamics.configuration_on`."""
PLACEMENT_ITERATIONS = 20


@dataclass(frozen=True)
class ContactState:
    """
    Full state: configuration (nq,), velocity (nv,), the feet on the ground and their anchors.

    ``anchors`` maps each foot of ``phase`` to its ground placement (the weld's target).
    """

    q: np.ndarray
    v: np.ndarray
    phase: Phase
    anchors: tuple[tuple[str, pin.SE3], ...]

    def anchor(self, name: str) -> pin.SE3:
        """Return the ground placement of a foot on the ground."""
        return dict(self.anchors)[name]


@dataclass(frozen=True)
class StepResult:
    """
    One physics step: the next state, the acceleration used.

    Every foot's ground reaction (zero off the ground; the wrench in the foot frame about the sole
    centre), the contact events of the step (``'lift_off:<foot>'``, ``'touchdown:<foot>'``) and,
    after a touchdown, the impact impulse (6,: N·s, N·m·s; foot frame) of every foot of the new
    phase.
    """

    state: ContactState
    acceleration: np.ndarray
    reactions: dict[str, GroundReaction]
    events: tuple[str, ...]
    impulses: dict[str, np.ndarray] = field(default_factory=dict)


def flat_on_ground(placement: pin.SE3) -> pin.SE3:
    """
    Return a placement moved onto the ground plane (z = 0) and levelled, keeping x.

    y and yaw.
    """
    x_axis = placement.rotation[:, 0]
    yaw = float(np.arctan2(x_axis[1], x_axis[0]))
    translation = placement.translation.copy()
    translation[2] = 0.0
    return pin.SE3(pin.utils.rotate('z', yaw), translation)


class ContactDynamics:
    """Constrained forward dynamics, impacts and ground reactions of a :class:`ContactRobot`."""

    def __init__(self, robot: ContactRobot) -> None:
        self.robot = robot
        self._model = robot.pin_model
        self._data = self._model.createData()
        self._prox = pin.ProximalSettings(PROXIMAL_ACCURACY, PROXIMAL_MU, PROXIMAL_ITERATIONS)
        self._constraints: dict[tuple, tuple[pin.StdVec_RigidConstraintModel,
                                             pin.StdVec_RigidConstraintData]] = {}

    # --- states -------------------------------------------------------------------------------
    def standing_state(self, joint_positions: np.ndarray | None = None) -> ContactState:
        """
        Every foot on the ground where it stands at these joint positions (default upright).

        At rest.

        The base is placed so that the push contact's sole lies flat on the ground at its upright
        place; the other feet are anchored where they then are.
        """
        robot = self.robot
        q = robot.q_neutral if joint_positions is None else robot.full_configuration(
            joint_positions)
        anchors = tuple((c.name, self.foot_placement(q, c.name)) for c in robot.contacts)
        return ContactState(q.copy(), np.zeros(robot.nv), robot.all_contacts, anchors)

    def foot_placement(self, q: np.ndarray, name: str) -> pin.SE3:
        """World placement of a foot's frame at configuration q."""
        pin.framesForwardKinematics(self._model, self._data, q)
        return pin.SE3(self._data.oMf[self.robot.contact(name).frame_id])

    def configuration_on(self, joint_positions: np.ndarray, name: str,
                         anchor: pin.SE3) -> np.ndarray:
        """
        Full configuration (nq,) with these joint positions (nu,) and the base placed so.

        That a foot's frame sits on ``anchor`` (Gauss–Newton on the base joints; exact for a foot
        pose the base can reach, as any pose in a planar model's plane).

        Raises ModelError when the base cannot put the foot there (residual above 1e-9).
        """
        robot = self.robot
        q = robot.full_configuration(joint_positions)
        base, frame = robot.base_index, robot.contact(name).frame_id
        for _ in range(PLACEMENT_ITERATIONS):
            pin.framesForwardKinematics(self._model, self._data, q)
            error = anchor.actInv(self._data.oMf[frame])
            residual = pin.log6(error).vector
            if np.max(np.abs(residual)) < PLACEMENT_TOLERANCE:
                return q
            pin.computeJointJacobians(self._model, self._data, q)
            jacobian = pin.Jlog6(error) @ pin.getFrameJacobian(self._model, self._data, frame,
                                                               pin.LOCAL)[:, base]
            q[base] -= np.linalg.lstsq(jacobian, residual, rcond=None)[0]
        raise ModelError(
            f'{robot.spec.path}: the base cannot put foot {name!r} on its ground placement at '
            f'joint positions {np.asarray(joint_positions).tolist()} (residual '
            f'{np.max(np.abs(residual)):.3g})')

    def velocity_on(self, q: np.ndarray, joint_velocities: np.ndarray, name: str) -> np.ndarray:
        """
        Full velocity (nv,) with these joint velocities (nu,) and the base velocity.

        That keeps a foot's frame still (least squares over its 6-D velocity).
        """
        robot = self.robot
        v = np.zeros(robot.nv)
        v[robot.v_index] = joint_velocities
        pin.computeJointJacobians(self._model, self._data, q)
        jacobian = pin.getFrameJacobian(self._model, self._data,
                                        robot.contact(name).frame_id, pin.LOCAL)
        v[robot.base_index] = np.linalg.lstsq(jacobian[:, robot.base_index], -jacobian @ v,
                                              rcond=None)[0]
        return v

    # --- forces -------------------------------------------------------------------------------
    def push_torque(self, q: np.ndarray, force_world: np.ndarray,
                    point: PushPoint | None) -> np.ndarray:
        """Generalised force (nv,) of a world force (3,) at a body point: J_pᵀ f."""
        if point is None or not np.any(force_world):
            return np.zeros(self.robot.nv)
        pin.computeJointJacobians(self._model, self._data, q)
        jac = pin.getJointJacobian(self._model, self._data, point.joint_id,
                                   pin.LOCAL_WORLD_ALIGNED)
        lever = self._data.oMi[point.joint_id].rotation @ point.local_point
        return jac[:3].T @ force_world + jac[3:].T @ (pin.skew(lever) @ force_world
                                                      )  # np.cross costs 15 µs

    def generalized_force(self, q: np.ndarray, v: np.ndarray, efforts: np.ndarray,
                          force_world: np.ndarray, point: PushPoint | None,
                          ) -> np.ndarray:
        """
        Efforts (nu,) on the controlled joints.

        The springs' and dampers' forces and the push (nv,).
        """
        tau = self.robot.actuation(efforts + self.robot.passive_efforts(q, v))
        return tau + self.push_torque(q, force_world, point)

    # --- dynamics -----------------------------------------------------------------------------
    def _phase_constraints(self, phase: Phase, anchors: tuple[tuple[str, pin.SE3], ...]) -> tuple:
        key = tuple((name, placement.homogeneous.tobytes()) for name, placement in anchors
                    if name in phase)
        if key not in self._constraints:
            if len(self._constraints) > 64:
                self._constraints.clear()
            models = []
            for name, placement in anchors:
                if name not in phase:
                    continue
                contact = self.robot.contact(name)
                cm = pin.RigidConstraintModel(pin.ContactType.CONTACT_6D, self._model,
                                              contact.joint_id, contact.placement, 0, placement,
                                              pin.LOCAL)
                cm.name = name
                cm.setBaumgarteCorrectorParameters(
                    pin.BaumgarteCorrectorParameters(BAUMGARTE_KP, BAUMGARTE_KD))
                models.append(cm)
            cms = pin.StdVec_RigidConstraintModel(models)
            cds = pin.StdVec_RigidConstraintData([cm.createData() for cm in cms])
            pin.initConstraintDynamics(self._model, self._data, cms, cds)
            self._constraints[key] = (cms, cds)
        return self._constraints[key]

    def solve(self, state: ContactState,
              tau: np.ndarray) -> tuple[np.ndarray, ContactState, dict[str, np.ndarray]]:
        """
        Accelerations (nv,) under generalised force tau, with unilateral feet released.

        Returns the acceleration, the state with its phase after any lift-off, and the contact
        wrench (6,: force, moment; foot frame, about the sole centre) of every foot in that phase.
        """
        while True:
            if not state.phase:
                return np.array(pin.aba(self._model, self._data, state.q, state.v, tau)), state, {}
            cms, cds = self._phase_constraints(state.phase, state.anchors)
            pin.initConstraintDynamics(self._model, self._data, cms, cds)
            a = np.array(
                pin.constraintDynamics(self._model, self._data, state.q, state.v, tau, cms, cds,
                                       self._prox))
            wrenches = {cm.name: np.array(cd.contact_force.vector) for cm, cd in zip(cms, cds)}
            lifting = [(w[2], name) for name, w in wrenches.items()
                       if self.robot.contact(name).spec.unilateral and w[2] < 0.0]
            if not lifting:
                return a, state, wrenches
            released = min(lifting)[1]
            state = replace(state, phase=state.phase - {released},
                            anchors=tuple(a for a in state.anchors if a[0] != released))

    def load_response(self, state: ContactState, efforts: np.ndarray) -> np.ndarray:
        """
        Each foot's normal force change per unit effort change (n_feet × nu, contact order).

        At ``state`` held fixed, from ``efforts`` (nu,): the feet's wrenches are affine in the
        efforts, so unit steps give the response exactly while every foot of the phase stays
        down (ModelError otherwise); a foot off the ground has a zero row.
        """
        robot = self.robot

        def normals(step: np.ndarray) -> np.ndarray:
            tau = self.generalized_force(state.q, state.v, efforts + step, np.zeros(3), None)
            _, solved, wrenches = self.solve(state, tau)
            if solved.phase != state.phase:
                lifted = sorted(state.phase - solved.phase)
                raise ModelError(f'{robot.spec.path}: a unit effort step lifts {lifted} off the '
                                 'ground: no load response there')
            return np.array([wrenches[c.name][2] if c.name in wrenches else 0.0
                             for c in robot.contacts])

        base = normals(np.zeros(robot.nu))
        return np.column_stack([normals(unit) - base for unit in np.eye(robot.nu)])

    def impact(
            self, q: np.ndarray, v: np.ndarray, phase: Phase,
            anchors: tuple[tuple[str, pin.SE3], ...]) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """
        Velocity (nv,) just after a rigid inelastic impact of every foot of ``phase``.

        And each foot's impulse (6,: N·s, N·m·s; foot frame).
        """
        cms, cds = self._phase_constraints(phase, anchors)
        pin.initConstraintDynamics(self._model, self._data, cms, cds)
        v_after = np.array(
            pin.impulseDynamics(self._model, self._data, q, v, cms, cds, 0.0, self._prox))
        return v_after, {cm.name: np.array(cd.contact_force.vector) for cm, cd in zip(cms, cds)}

    def step(self, state: ContactState, efforts: np.ndarray, force_world: np.ndarray,
             point: PushPoint | None, dt: float) -> StepResult:
        """
        One semi-implicit Euler step under held efforts (nu,) and a push.

        Contact events included.
        """
        tau = self.generalized_force(state.q, state.v, efforts, force_world, point)
        a, solved, wrenches = self.solve(state, tau)
        events = [f'lift_off:{name}' for name in sorted(state.phase - solved.phase)]
        v = solved.v + dt * a
        q = np.array(pin.integrate(self._model, solved.q, dt * v))
        phase, anchors = solved.phase, solved.anchors
        pin.forwardKinematics(self._model, self._data, q, v)
        pin.updateFramePlacements(self._model, self._data)
        landed, impulses = [], {}
        for contact in self.robot.contacts:
            if contact.name in phase:
                continue
            placement = self._data.oMf[contact.frame_id]
            sinking = pin.getFrameVelocity(self._model, self._data, contact.frame_id,
                                           pin.LOCAL_WORLD_ALIGNED).linear[2]
            if placement.translation[2] <= 0.0 and sinking <= 0.0:
                landed.append(contact.name)
                anchors = anchors + ((contact.name, flat_on_ground(pin.SE3(placement))),)
        if landed:
            phase = phase | frozenset(landed)
            v, impulses = self.impact(q, v, phase, anchors)
            events += [f'touchdown:{name}' for name in landed]
        reactions = {
            c.name:
            GroundReaction(wrenches[c.name][:3], wrenches[c.name][3:])
            if c.name in wrenches else GroundReaction(np.zeros(3), np.zeros(3))
            for c in self.robot.contacts
        }
        return StepResult(ContactState(q, v, phase, anchors), a, reactions, tuple(events),
                          impulses)

    # --- checks -------------------------------------------------------------------------------
    def constraint_residual(self, state: ContactState) -> float:
        """Largest placement error (m or rad) of a foot on the ground from its anchor."""
        worst = 0.0
        for name, anchor in state.anchors:
            error = pin.log6(anchor.actInv(self.foot_placement(state.q, name))).vector
            worst = max(worst, float(np.max(np.abs(error))))
        return worst

    def contact_jacobian(self, q: np.ndarray, phase: Phase) -> np.ndarray:
        """Stacked 6-D frame Jacobians (6·|phase| × nv, foot frames) of the feet of a phase."""
        pin.computeJointJacobians(self._model, self._data, q)
        pin.framesForwardKinematics(self._model, self._data, q)
        rows = [pin.getFrameJacobian(self._model, self._data, c.frame_id, pin.LOCAL)
                for c in self.robot.contacts if c.name in phase]
        return np.vstack(rows) if rows else np.zeros((0, self.robot.nv))

    def energy(self, q: np.ndarray, v: np.ndarray) -> float:
        """Kinetic, gravitational and spring potential energy, in J."""
        kinetic = pin.computeKineticEnergy(self._model, self._data, q, v)
        potential = pin.computePotentialEnergy(self._model, self._data, q)
        spring = 0.5 * float(np.sum(self.robot.stiffness * q[self.robot.q_index] ** 2))
        return float(kinetic + potential + spring)
