"""Constant-push equilibria and the discrete LQR about them."""
from pathlib import Path

from balance_ros.core.dynamics.rigid import Dynamics
from balance_ros.core.errors import EquilibriumError
from balance_ros.core.model.robot import PushPoint, RobotModel
from balance_ros.core.optimization.config import load_optimize_config
from balance_ros.core.optimization.equilibrium import equilibrium
from balance_ros.core.optimization.lqr import closed_loop_spectral_radius, linearize, lqr_gains
from balance_ros.core.optimization.rollout import RolloutFactory
import numpy as np
import pinocchio as pin
import pytest

HEAD = 1.4918
MODELS_MD_LQR = np.array([[691.0, 156.0, 207.0, 53.0], [119.0, 140.0, 43.0, 28.0]])
"""Sanity gains of shared/models.md for Q = I4, R = 0.02 I2, T = 0.01 s at upright."""


@pytest.fixture(scope='module')
def factory(sagittal_model: RobotModel, optimize_config_path: Path) -> RolloutFactory:
    """Rollouts with the shipped config's settings (T = 10 ms, 1 ms physics, paper weights)."""
    return RolloutFactory(sagittal_model, load_optimize_config(optimize_config_path).rollout)


def _push(force_x: float) -> np.ndarray:
    """Return a horizontal world force along x (N)."""
    return np.array([force_x, 0.0, 0.0])


@pytest.mark.parametrize(('height', 'force_x'), [(HEAD, 10.0), (HEAD, 30.0), (HEAD, 60.0),
                                                 (HEAD, -30.0), (1.1, 50.0), (0.5, 80.0),
                                                 (0.5, -80.0), ])
def test_equilibrium_needs_no_torque(sagittal_model: RobotModel, height: float,
                                     force_x: float) -> None:
    """At the returned posture the static torques against gravity and the push vanish."""
    point = sagittal_model.push_point(height)
    q = equilibrium(sagittal_model, _push(force_x), point)
    assert np.all(q > sagittal_model.position_lower) and np.all(q < sagittal_model.position_upper)
    assert np.max(np.abs(q)) > 1e-3  # a real lean, not upright
    np.testing.assert_allclose(
        Dynamics(sagittal_model).static_torque(q, _push(force_x), point), 0.0, atol=1e-8)


@pytest.mark.parametrize('height', [HEAD, 1.1, 0.5])
def test_lean_is_into_the_push(sagittal_model: RobotModel, height: float) -> None:
    """A forward push gives a positive (backward) ankle angle; the CoM moves behind the ankle."""
    q = equilibrium(sagittal_model, _push(30.0), sagittal_model.push_point(height))
    assert q[0] > 0.0
    pm = sagittal_model.pin_model
    com = pin.centerOfMass(pm, pm.createData(), q)
    assert com[0] < 0.0


@pytest.mark.parametrize('force_x', [5.0, 20.0, 40.0])
def test_forward_backward_symmetry(sagittal_model: RobotModel, force_x: float) -> None:
    """The model is symmetric about upright, so ∓F give mirrored leans."""
    point = sagittal_model.push_point(HEAD)
    forward = equilibrium(sagittal_model, _push(force_x), point)
    backward = equilibrium(sagittal_model, _push(-force_x), point)
    np.testing.assert_allclose(backward, -forward, atol=1e-9)


@pytest.mark.parametrize(('height', 'force_x', 'joint'), [(HEAD, 90.0, 'hip'),
                                                          (HEAD, -250.0, 'ankle')])
def test_push_beyond_the_limits(sagittal_model: RobotModel, height: float, force_x: float,
                                joint: str) -> None:
    """
    A push whose lean leaves the joint limits has no equilibrium.

    Forward pushes lean the trunk back into the hip's 0.52 rad limit (at ~80 N); backward pushes
    bend it forward, where the hip has room to -2.18 rad, until the ankle passes -0.52 rad.
    """
    with pytest.raises(EquilibriumError, match=f"leaves the limits.*'{joint}'"):
        equilibrium(sagittal_model, _push(force_x), sagittal_model.push_point(height))


@pytest.fixture(scope='module')
def head_point(sagittal_model: RobotModel) -> PushPoint:
    """Return the head push point."""
    return sagittal_model.push_point(HEAD)


def test_upright_lqr_matches_models_md(factory: RolloutFactory, head_point: PushPoint) -> None:
    """K at upright with the paper's weights is the models.md sanity matrix (±2 %)."""
    gains = lqr_gains(factory, np.zeros(4), np.zeros(3), head_point)
    np.testing.assert_allclose(gains, MODELS_MD_LQR, rtol=0.02)


def test_upright_closed_loop_is_stable(factory: RolloutFactory, head_point: PushPoint) -> None:
    """Upright is open-loop unstable and the LQR stabilises it."""
    a, _ = linearize(factory, np.zeros(4), np.zeros(3), head_point)
    assert np.max(np.abs(np.linalg.eigvals(a))) > 1.0
    gains = lqr_gains(factory, np.zeros(4), np.zeros(3), head_point)
    assert closed_loop_spectral_radius(factory, gains, np.zeros(4), np.zeros(3), head_point) < 1.0


def test_constant_push_closed_loop_is_stable(
    sagittal_model: RobotModel, factory: RolloutFactory, head_point: PushPoint,
) -> None:
    """
    At the 30 N head-push equilibrium the linearisation is unstable open-loop.

    Stable with its LQR.
    """
    force = _push(30.0)
    x_eq = np.concatenate([equilibrium(sagittal_model, force, head_point), np.zeros(2)])
    a, b = linearize(factory, x_eq, force, head_point)
    # x_eq is a fixed point of the period map under zero torque (that is what equilibrium means).
    period = factory.open_loop_period(head_point.joint_id)
    np.testing.assert_allclose(
        np.array(period(x_eq, np.zeros(2), force, head_point.local_point)).ravel(), x_eq,
        atol=1e-9)
    assert np.max(np.abs(np.linalg.eigvals(a))) > 1.0
    gains = lqr_gains(factory, x_eq, force, head_point)
    assert closed_loop_spectral_radius(factory, gains, x_eq, force, head_point) < 1.0
