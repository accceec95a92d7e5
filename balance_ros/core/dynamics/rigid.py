"""
Numerical dynamics through Pinocchio: forward dynamics, ground reaction, integration.

This is the simulator's physics.  The optimiser uses :mod:`balance_ros.core.dynamics.symbolic`, a
CasADi transcription of the same Pinocchio model that tests check against this module.
"""

from __future__ import annotations

from dataclasses import dataclass

from balance_ros.core.model.robot import FootLimits, PushPoint, RobotModel
import numpy as np
import pinocchio as pin


@dataclass(frozen=True)
class GroundReaction:
    """
    The wrench the ground exerts on the robot through the massless foot.

    ``force`` and ``moment`` are in the world frame, the moment about the sole origin
    (the ankle's projection on the ground).  ``cop`` is the centre of pressure (x, y).
    """

    force: np.ndarray
    moment: np.ndarray

    @property
    def normal(self) -> float:
        """Return normal force (N), positive when the ground pushes up."""
        return float(self.force[2])

    @property
    def cop(self) -> np.ndarray:
        """Centre of pressure (m) relative to the sole origin; nan without contact force."""
        fz = self.force[2]
        if fz <= 0:
            return np.array([np.nan, np.nan])
        return np.array([-self.moment[1] / fz, self.moment[0] / fz])

    def foot_violations(self, foot: FootLimits) -> np.ndarray:
        """Excess over each physical-foot bound: (lift-off, slip, CoP x, CoP y); <= 0 is fine."""
        fz = self.force[2]
        tangential = float(np.hypot(self.force[0], self.force[1]))
        return np.array(
            [
                -fz,
                tangential - foot.friction_coefficient * fz,
                abs(self.moment[1]) - foot.cop_half_length * fz,
                abs(self.moment[0]) - foot.cop_half_width * fz,
            ]
        )


class Dynamics:
    """Forward dynamics and ground reaction of a model with one horizontal push."""

    def __init__(self, model: RobotModel) -> None:
        self.model = model
        self._data = model.pin_model.createData()
        self._roots = [
            j for j in range(1, model.pin_model.njoints) if model.pin_model.parents[j] == 0
        ]

    def _external_forces(self, q: np.ndarray, force_world: np.ndarray,
                         point: PushPoint | None) -> list:
        fext = [pin.Force.Zero() for _ in range(self.model.pin_model.njoints)]
        if point is not None and np.any(force_world):
            pin.forwardKinematics(self.model.pin_model, self._data, q)
            rotation = self._data.oMi[point.joint_id].rotation
            linear = rotation.T @ force_world
            fext[point.joint_id] = pin.Force(linear, np.cross(point.local_point, linear))
        return fext

    def acceleration(
        self, q: np.ndarray, v: np.ndarray, tau: np.ndarray,
        force_world: np.ndarray, point: PushPoint | None,
    ) -> np.ndarray:
        """Joint accelerations under torques ``tau`` and the push."""
        fext = self._external_forces(q, force_world, point)
        return np.array(pin.aba(self.model.pin_model, self._data, q, v, tau, fext))

    def ground_reaction(
        self, q: np.ndarray, v: np.ndarray, a: np.ndarray,
        force_world: np.ndarray, point: PushPoint | None,
    ) -> GroundReaction:
        """Return the ground's wrench on the robot for a given motion (inverse dynamics)."""
        fext = self._external_forces(q, force_world, point)
        pin.rnea(self.model.pin_model, self._data, q, v, a, fext)
        pin.forwardKinematics(self.model.pin_model, self._data, q)  # rnea leaves oMi stale
        force = np.zeros(3)
        moment = np.zeros(3)
        for j in self._roots:
            world = self._data.oMi[j].act(self._data.f[j])
            force += world.linear
            moment += world.angular
        return GroundReaction(force, moment)

    def static_torque(self, q: np.ndarray, force_world: np.ndarray,
                      point: PushPoint | None) -> np.ndarray:
        """Torques that hold posture ``q`` still against gravity and the push."""
        fext = self._external_forces(q, force_world, point)
        zero = np.zeros(self.model.nq)
        return np.array(pin.rnea(self.model.pin_model, self._data, q, zero, zero, fext))

    def step(
        self, x: np.ndarray, tau: np.ndarray, force_world: np.ndarray,
        point: PushPoint | None, dt: float,
    ) -> tuple[np.ndarray, np.ndarray]:
        """One semi-implicit Euler step; returns the next state and the acceleration used."""
        n = self.model.nq
        q, v = x[:n], x[n:]
        a = self.acceleration(q, v, tau, force_world, point)
        v_next = v + dt * a
        return np.concatenate([q + dt * v_next, v_next]), a

    def energy(self, x: np.ndarray) -> float:
        """Kinetic plus gravitational potential energy, in J."""
        n = self.model.nq
        q, v = x[:n], x[n:]
        kinetic = pin.computeKineticEnergy(self.model.pin_model, self._data, q, v)
        potential = pin.computePotentialEnergy(self.model.pin_model, self._data, q)
        return float(kinetic + potential)
