"""
Mirror images of states, efforts and gains for a model that is symmetric across the x–z plane.

A model file's ``mirror`` section pairs every controlled joint with its mirror twin and says
whose coordinate flips sign.  Reflecting y → −y maps a push of direction α to −α, a state x to
P_x x and efforts u to P u, with P the signed permutation of the joints and P_x = blkdiag(P, P);
a gain K that answers a push answers its mirror image as P K P_xᵀ.
"""

from __future__ import annotations

from balance_ros.core.errors import ConfigError
from balance_ros.core.model.contact_robot import ContactRobot
import numpy as np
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


def mirror_gains(robot: ContactRobot, gains: np.ndarray, desired: np.ndarray,
                 desired_effort: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Return the mirror image of (K (nu × nx), x_d (nx,), u_d (nu,))."""
    p = mirror_matrix(robot)
    px = scipy.linalg.block_diag(p, p)
    return p @ gains @ px.T, px @ desired, p @ desired_effort
