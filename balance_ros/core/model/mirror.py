"""
Mirror images of states, efforts and gains for a model that is symmetric across the x–z plane.

A model file's ``mirror`` section pairs every controlled joint with its mirror twin and says
whose coordinate flips sign.  Reflecting y → −y maps a push of direction α to −α, a state x to
P_x x and efforts u to P u, with P the signed permutation of the joints and P_x = blkdiag(P, P);
a gain K that answers a push answers its mirror image as P K P_xᵀ.
"""

from __future__ import annotations

from collections.abc import Iterable

from balance_ros.core.errors import ConfigError
from balance_ros.core.model.contact_robot import ContactRobot
import numpy as np
import pinocchio
import scipy.linalg


def mirror_matrix(robot: ContactRobot) -> np.ndarray:
    """P (nu × nu): (P u)_i = sign_i · u_twin(i); ConfigError when the model has no mirror."""
    if not robot.spec.mirror:
        raise ConfigError(f'{robot.spec.path}: the model file has no mirror section')
    index = {name: i for i, name in enumerate(robot.joint_names)}
    matrix = np.zeros((robot.nu, robot.nu))
    for joint, twin, sign in robot.spec.mirror:
        matrix[index[joint], index[twin]] = sign
    return matrix


def mirror_direction(direction: float) -> float:
    """Return the direction (rad) of a push's mirror image: α → −α."""
    return -direction


def mirror_sources(robot: ContactRobot, height: float,
                   directions: Iterable[float]) -> dict[float, float]:
    """
    Return the directions whose pushes at ``height`` are mirror images of others' (→ the source).

    Empty unless the model is mirror-symmetric (its model file's ``mirror``) and the push point at
    ``height`` lies on the mirror plane (y = 0 at upright); then a direction α < 0 whose mirror
    image −α is among ``directions`` maps to it (the source is the larger of the two).
    """
    if not robot.spec.mirror or abs(_upright_point(robot, height)[1]) > 1e-9:
        return {}
    directions = list(directions)
    sources = {}
    for direction in directions:
        source = mirror_direction(direction)
        match = [d for d in directions if abs(source - d) < 1e-12]
        if source > direction and match:
            sources[direction] = match[0]
    return sources


def _upright_point(robot: ContactRobot, height: float) -> np.ndarray:
    """World position (3,) at upright of the point a push at ``height`` acts on."""
    point = robot.push_point(height)
    data = robot.pin_model.createData()
    pinocchio.forwardKinematics(robot.pin_model, data, robot.q_neutral)
    return np.asarray(data.oMi[point.joint_id].act(point.local_point))


def mirror_gains(robot: ContactRobot, gains: np.ndarray, desired: np.ndarray,
                 desired_effort: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Return the mirror image of (K (nu × nx), x_d (nx,), u_d (nu,))."""
    p = mirror_matrix(robot)
    px = scipy.linalg.block_diag(p, p)
    return p @ gains @ px.T, px @ desired, p @ desired_effort
