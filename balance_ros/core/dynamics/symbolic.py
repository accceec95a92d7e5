"""
CasADi transcription of a Pinocchio model's rigid-body dynamics.

Recursive Newton-Euler in Pinocchio's conventions (spatial vectors linear-first, joint
frames from ``model.jointPlacements``, inertias from ``model.inertias``), built as CasADi
SX expressions so that rollouts can be differentiated exactly and compiled.  Only the
numbers come from Pinocchio; tests check every output against :mod:`dynamics`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from balance_ros.core.errors import ModelError
from balance_ros.core.model.robot import GRAVITY, RobotModel
import casadi as ca
import numpy as np
import pinocchio as pin


@dataclass(frozen=True)
class _Joint:
    parent: int
    index: int
    placement_rotation: np.ndarray
    placement_translation: np.ndarray
    axis: np.ndarray
    revolute: bool
    mass: float
    com: np.ndarray
    inertia: np.ndarray


def _skew_rotation(axis: np.ndarray, angle: ca.SX) -> ca.SX:
    k = ca.SX(np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]]))
    return ca.SX.eye(3) + ca.sin(angle) * k + (1 - ca.cos(angle)) * (k @ k)


def _joints(pm: pin.Model, label: str) -> list[_Joint]:
    joints = []
    for j in range(1, pm.njoints):
        joint = pm.joints[j]
        jdata = joint.createData()
        joint.calc(jdata, np.zeros(joint.nq))
        subspace = np.array(jdata.S).reshape(6)
        linear, angular = subspace[:3], subspace[3:]
        if np.linalg.norm(angular) > 0.5 and np.linalg.norm(linear) < 1e-12:
            axis, revolute = angular, True
        elif np.linalg.norm(linear) > 0.5 and np.linalg.norm(angular) < 1e-12:
            axis, revolute = linear, False
        else:
            raise ModelError(f'{label}: joint {pm.names[j]} is neither revolute nor prismatic')
        placement = pm.jointPlacements[j]
        inertia = pm.inertias[j]
        joints.append(
            _Joint(
                parent=pm.parents[j],
                index=joint.idx_v,
                placement_rotation=np.array(placement.rotation),
                placement_translation=np.array(placement.translation),
                axis=axis / np.linalg.norm(axis),
                revolute=revolute,
                mass=float(inertia.mass),
                com=np.array(inertia.lever),
                inertia=np.array(inertia.inertia),
            )
        )
    return joints


class SymbolicModel:
    """
    Symbolic inverse and forward dynamics, ground reaction and push forces of a model.

    ``model`` is a :class:`RobotModel` or a contact robot (anything with a ``pin_model`` of
    one-degree-of-freedom joints); joint armatures are part of the mass matrix.
    """

    def __init__(self, model: RobotModel | Any) -> None:
        self.model = model
        pm = model.pin_model
        if pm.nq != pm.nv or pm.nq != pm.njoints - 1:
            raise ModelError(
                f'{pm.name}: the CasADi transcription needs one-degree-of-freedom joints only')
        self._joints = _joints(pm, pm.name)
        self.nq = pm.nq
        self._armature = np.array(pm.armature, dtype=float)

    def _kinematics(self, q: ca.SX) -> list[tuple[ca.SX, ca.SX]]:
        """Parent-from-joint transforms (R, p) of every joint at q (index = joint id - 1)."""
        transforms = []
        for joint in self._joints:
            qi = q[joint.index]
            rot0 = ca.SX(joint.placement_rotation)
            trans0 = ca.SX(joint.placement_translation)
            if joint.revolute:
                rot, trans = rot0 @ _skew_rotation(joint.axis, qi), trans0
            else:
                rot, trans = rot0, trans0 + rot0 @ ca.SX(joint.axis) * qi
            transforms.append((rot, trans))
        return transforms

    def world_transforms(self, q: ca.SX) -> list[tuple[ca.SX, ca.SX]]:
        """World placement (R (3 × 3), p (3,)) of every joint frame (index = joint id - 1)."""
        world: list[tuple[ca.SX, ca.SX]] = []
        for joint, (rot, trans) in zip(self._joints, self._kinematics(q)):
            if joint.parent == 0:
                world.append((rot, trans))
            else:
                parent_rot, parent_trans = world[joint.parent - 1]
                world.append((parent_rot @ rot, parent_trans + parent_rot @ trans))
        return world

    def world_rotations(self, q: ca.SX) -> list[ca.SX]:
        """World orientation of every joint frame."""
        rotations: list[ca.SX] = []
        for joint, (rot, _) in zip(self._joints, self._kinematics(q)):
            rotations.append(rot if joint.parent == 0 else rotations[joint.parent - 1] @ rot)
        return rotations

    def push_wrench(self, q: ca.SX, force_world: ca.SX, joint_id: int,
                    local_point: ca.SX | np.ndarray) -> ca.SX:
        """Spatial force (linear, angular) in the joint frame of a world force at a body point."""
        rotation = self.world_rotations(q)[joint_id - 1]
        linear = rotation.T @ force_world
        return ca.vertcat(linear, ca.cross(ca.SX(local_point), linear))

    def rnea(
        self, q: ca.SX, v: ca.SX, a: ca.SX, gravity: bool,
        fext: dict[int, ca.SX] | None = None,
    ) -> tuple[ca.SX, ca.SX]:
        """Joint torques and the root wrench (world frame, 6-vector linear-first) for a motion."""
        fext = fext or {}
        transforms = self._kinematics(q)
        zero3 = ca.SX.zeros(3)
        base_acc = (ca.SX(np.array([0.0, 0.0, GRAVITY])) if gravity else zero3, zero3)
        vel: list[tuple[ca.SX, ca.SX]] = []
        acc: list[tuple[ca.SX, ca.SX]] = []
        world: list[tuple[ca.SX, ca.SX]] = []
        forces: list[list[ca.SX]] = []
        for i, (joint, (rot, trans)) in enumerate(zip(self._joints, transforms)):
            if joint.parent == 0:
                v_parent, a_parent = (zero3, zero3), base_acc
                world.append((rot, trans))
            else:
                v_parent, a_parent = vel[joint.parent - 1], acc[joint.parent - 1]
                w_rot, w_trans = world[joint.parent - 1]
                world.append((w_rot @ rot, w_trans + w_rot @ trans))
            s_lin, s_ang = self._subspace(joint)
            qd, qdd = v[joint.index], a[joint.index]
            vi = _act_inv_motion(rot, trans, v_parent)
            vi = (vi[0] + s_lin * qd, vi[1] + s_ang * qd)
            ai = _act_inv_motion(rot, trans, a_parent)
            cross = _cross_motion(vi, (s_lin * qd, s_ang * qd))
            ai = (ai[0] + s_lin * qdd + cross[0], ai[1] + s_ang * qdd + cross[1])
            vel.append(vi)
            acc.append(ai)
            f_ia = _inertia_times(joint, ai)
            f_iv = _cross_force(vi, _inertia_times(joint, vi))
            fi = [f_ia[0] + f_iv[0], f_ia[1] + f_iv[1]]
            if (i + 1) in fext:
                fi = [fi[0] - fext[i + 1][:3], fi[1] - fext[i + 1][3:]]
            forces.append(fi)
        tau = [None] * self.nq
        root = [ca.SX.zeros(3), ca.SX.zeros(3)]
        for i in reversed(range(len(self._joints))):
            joint = self._joints[i]
            s_lin, s_ang = self._subspace(joint)
            tau[joint.index] = ca.dot(s_lin, forces[i][0]) + ca.dot(s_ang, forces[i][1])
            if joint.parent == 0:
                moved = _act_force(*world[i], forces[i])
                root = [root[0] + moved[0], root[1] + moved[1]]
            else:
                rot, trans = transforms[i]
                moved = _act_force(rot, trans, forces[i])
                parent = forces[joint.parent - 1]
                parent[0] = parent[0] + moved[0]
                parent[1] = parent[1] + moved[1]
        return ca.vertcat(*tau), ca.vertcat(root[0], root[1])

    @staticmethod
    def _subspace(joint: _Joint) -> tuple[ca.SX, ca.SX]:
        axis = ca.SX(joint.axis)
        return (ca.SX.zeros(3), axis) if joint.revolute else (axis, ca.SX.zeros(3))

    def mass_and_bias(
        self, q: ca.SX, v: ca.SX, fext: dict[int, ca.SX] | None = None,
    ) -> tuple[ca.SX, ca.SX, ca.SX, ca.SX]:
        """
        Mass matrix M (nq × nq, armature included), bias b (gravity, Coriolis, external forces).

        And the root wrench's bias (6,) and its map from accelerations (6 × nq).
        """
        bias, root_bias = self.rnea(q, v, ca.SX.zeros(self.nq), True, fext)
        columns, root_columns = [], []
        zero = ca.SX.zeros(self.nq)
        for k in range(self.nq):
            unit = ca.SX.zeros(self.nq)
            unit[k] = 1
            col, root_col = self.rnea(q, zero, unit, False)
            columns.append(col)
            root_columns.append(root_col)
        mass = ca.horzcat(*columns) + ca.diag(ca.DM(self._armature))
        return mass, bias, root_bias, ca.horzcat(*root_columns)

    def forward(self, q: ca.SX, v: ca.SX, tau: ca.SX,
                fext: dict[int, ca.SX] | None = None) -> tuple[ca.SX, ca.SX]:
        """Joint accelerations and the ground's root wrench under torques and external forces."""
        mass, bias, root_bias, root_map = self.mass_and_bias(q, v, fext)
        accel = ca.solve(mass, tau - bias)
        return accel, root_bias + root_map @ accel


def _act_inv_motion(rot: ca.SX, trans: ca.SX, m: tuple[ca.SX, ca.SX]) -> tuple[ca.SX, ca.SX]:
    lin, ang = m
    return rot.T @ (lin - ca.cross(trans, ang)), rot.T @ ang


def _act_force(rot: ca.SX, trans: ca.SX,
               f: list[ca.SX] | tuple[ca.SX, ca.SX]) -> tuple[ca.SX, ca.SX]:
    lin = rot @ f[0]
    return lin, rot @ f[1] + ca.cross(trans, lin)


def _cross_motion(m1: tuple[ca.SX, ca.SX], m2: tuple[ca.SX, ca.SX]) -> tuple[ca.SX, ca.SX]:
    return ca.cross(m1[1], m2[0]) + ca.cross(m1[0], m2[1]), ca.cross(m1[1], m2[1])


def _cross_force(m: tuple[ca.SX, ca.SX], f: tuple[ca.SX, ca.SX]) -> tuple[ca.SX, ca.SX]:
    return ca.cross(m[1], f[0]), ca.cross(m[1], f[1]) + ca.cross(m[0], f[0])


def _inertia_times(joint: _Joint, m: tuple[ca.SX, ca.SX]) -> tuple[ca.SX, ca.SX]:
    com = ca.SX(joint.com)
    lin = joint.mass * (m[0] - ca.cross(com, m[1]))
    return lin, ca.SX(joint.inertia) @ m[1] + ca.cross(com, lin)
