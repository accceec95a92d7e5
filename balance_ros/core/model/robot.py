"""
Robot models loaded from URDF through Pinocchio.

The URDF is the only copy of a model's masses, geometry and joint limits: every other
module reads them from the :class:`RobotModel` built here.  Joint counts are never
hard-coded; a model is any fixed-base chain or tree of one-degree-of-freedom joints.
"""

from __future__ import annotations

from dataclasses import dataclass
import hashlib
from pathlib import Path

from balance_ros.core.errors import ModelError
import numpy as np
import pinocchio as pin

GRAVITY = 9.81
"""Gravity magnitude (m/s²) used by every model."""


@dataclass(frozen=True)
class PushPoint:
    """Where a horizontal push at a given height acts: a joint's body and a point in its frame."""

    joint_id: int
    link_name: str
    local_point: np.ndarray
    height: float


@dataclass(frozen=True)
class FootLimits:
    """The physical foot: friction coefficient and centre-of-pressure half-extents (m)."""

    friction_coefficient: float
    cop_half_length: float
    cop_half_width: float


@dataclass(frozen=True, eq=False)
class RobotModel:
    """A fixed-base robot: its Pinocchio model plus the names and limits the core needs."""

    name: str
    urdf_path: Path
    checksum: str
    pin_model: pin.Model
    joint_names: tuple[str, ...]
    position_lower: np.ndarray
    position_upper: np.ndarray
    effort_limit: np.ndarray
    push_frame: str

    @property
    def nq(self) -> int:
        """Return the number of joint positions (equal to the number of velocities)."""
        return len(self.joint_names)

    @property
    def nu(self) -> int:
        """Return the number of efforts (every joint is actuated)."""
        return self.nq

    @property
    def nx(self) -> int:
        """State size: positions then velocities."""
        return 2 * self.nq

    @property
    def state_names(self) -> tuple[str, ...]:
        """State order: every joint's position, then every joint's velocity."""
        return tuple(f'{j}.position' for j in self.joint_names) + tuple(
            f'{j}.velocity' for j in self.joint_names
        )

    @property
    def total_mass(self) -> float:
        """Total mass in kg."""
        return float(pin.computeTotalMass(self.pin_model))

    def upright_frame_height(self, frame: str) -> float:
        """Height (m) of a frame above the ground at q = 0."""
        frame_id = self._frame_id(frame)
        data = self.pin_model.createData()
        pin.framesForwardKinematics(self.pin_model, data, np.zeros(self.nq))
        return float(data.oMf[frame_id].translation[2])

    def head_height(self) -> float:
        """Height (m) of the push frame (the head) when upright."""
        return self.upright_frame_height(self.push_frame)

    def push_point(self, height: float) -> PushPoint:
        """
        Return the body point at ``height`` above the ground (upright) on the chain to the head.

        The push acts on the most distal link of the root-to-head chain whose joint lies at
        or below that height, at the point that sits at that height when upright.
        """
        top = self.head_height()
        if not (0.0 <= height <= top + 1e-9):
            raise ModelError(
                f'{self.urdf_path}: push height {height:.4f} m is outside the body (0 to '
                f'{top:.4f} m)'
            )
        data = self.pin_model.createData()
        pin.forwardKinematics(self.pin_model, data, np.zeros(self.nq))
        joint_id = self.pin_model.frames[self._frame_id(self.push_frame)].parentJoint
        chain = []
        while joint_id > 0:
            chain.append(joint_id)
            joint_id = self.pin_model.parents[joint_id]
        for jid in chain:  # from the head downwards
            if data.oMi[jid].translation[2] <= height + 1e-12:
                world_point = np.array([data.oMi[jid].translation[0], 0.0, height])
                local = data.oMi[jid].actInv(world_point)
                link = self._link_of_joint(jid)
                return PushPoint(jid, link, np.asarray(local, dtype=float), float(height))
        raise ModelError(
            f'{self.urdf_path}: no link of the head chain lies at height {height:.4f} m')

    @property
    def foot_joint_mask(self) -> np.ndarray:
        """1.0 for joints attached to the foot (the root's children), else 0.0; by joint index."""
        mask = np.zeros(self.nq)
        for j in range(1, self.pin_model.njoints):
            if self.pin_model.parents[j] == 0:
                mask[self.pin_model.joints[j].idx_v] = 1.0
        return mask

    @property
    def weight(self) -> float:
        """Body weight, in N."""
        return self.total_mass * GRAVITY

    def foot_limits(self, friction_coefficient: float = 1.0) -> FootLimits:
        """
        Physical foot whose CoP bound is the root joints' torque cap at body weight.

        The paper caps the ankle torque "to prevent the foot from tilting": that cap divided by
        body weight is the distance from the ankle to the edge of the sole.
        """
        half = float(np.min(self.effort_limit[self.foot_joint_mask > 0])) / self.weight
        return FootLimits(friction_coefficient, half, half)

    def _frame_id(self, frame: str) -> int:
        if not self.pin_model.existFrame(frame):
            raise ModelError(f"{self.urdf_path}: no frame named '{frame}'")
        return self.pin_model.getFrameId(frame)

    def _link_of_joint(self, joint_id: int) -> str:
        for frame in self.pin_model.frames:
            if frame.parentJoint == joint_id and frame.type == pin.FrameType.BODY:
                return frame.name
        return self.pin_model.names[joint_id]


def file_checksum(path: Path) -> str:
    """SHA-256 hex digest of a file's bytes."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def load_model(urdf_path: str | Path, push_frame: str = 'head') -> RobotModel:
    """Load and validate a fixed-base URDF of one-degree-of-freedom joints."""
    path = Path(urdf_path)
    if not path.is_file():
        raise ModelError(f'{path}: URDF file not found')
    try:
        pin_model = pin.buildModelFromUrdf(str(path))
    except (RuntimeError, ValueError) as exc:
        raise ModelError(f'{path}: cannot parse URDF: {exc}') from exc
    if pin_model.nq != pin_model.nv or pin_model.nq != pin_model.njoints - 1:
        raise ModelError(f'{path}: every joint must be a single revolute or prismatic joint')
    lower = np.array(pin_model.lowerPositionLimit, dtype=float)
    upper = np.array(pin_model.upperPositionLimit, dtype=float)
    effort = np.array(pin_model.effortLimit, dtype=float)
    names = tuple(pin_model.names[1:])
    for i, name in enumerate(names):
        if not (np.isfinite(lower[i]) and np.isfinite(upper[i]) and lower[i] < upper[i]):
            raise ModelError(f"{path}: joint '{name}' needs finite position limits lower < upper")
        if not (np.isfinite(effort[i]) and effort[i] > 0):
            raise ModelError(f"{path}: joint '{name}' needs a positive effort limit")
    model = RobotModel(
        name=pin_model.name,
        urdf_path=path,
        checksum=file_checksum(path),
        pin_model=pin_model,
        joint_names=names,
        position_lower=lower,
        position_upper=upper,
        effort_limit=effort,
        push_frame=push_frame,
    )
    model._frame_id(push_frame)
    return model
