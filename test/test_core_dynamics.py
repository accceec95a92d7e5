"""
Pinocchio dynamics, ground reaction, CasADi transcription and compiled rollouts.

Checked against a hand-derived two-link pendulum and against each other.

Hand model (shared/models.md): link 1 (legs) pivots at the ankle, link 2 (trunk) at the hip, 0.661
m up link 1.  Angles are positive counter-clockwise in the x-z plane (leaning backward, towards
-x); θ1 is the ankle angle and θ1 + θ2 the trunk's absolute angle.  A point r up a link at angle φ
sits at (-r sin φ, r cos φ).  Lagrange's equations give M(q)q̈ + C(q, q̇)q̇ + g(q) = τ + Jᵀf.
"""
from dataclasses import dataclass, replace
from pathlib import Path

from balance_ros.core.control.law import control_torque, effort_bounds
from balance_ros.core.dynamics.rigid import Dynamics
from balance_ros.core.dynamics.symbolic import SymbolicModel
from balance_ros.core.model.push import force_profile, Push, PushKind
from balance_ros.core.model.robot import RobotModel
from balance_ros.core.optimization.config import load_optimize_config
from balance_ros.core.optimization.rollout import RolloutFactory
import casadi as ca
import numpy as np
import pytest


@dataclass(frozen=True)
class TwoLink:
    """The sagittal model's equations of motion written out by hand from models.md."""

    m1: float = 19.474
    m2: float = 29.492
    c1: float = 0.4297     # legs CoM above the ankle
    c2: float = 0.2611     # trunk CoM above the hip
    l1: float = 0.661      # ankle to hip
    i1: float = 1.2282     # about the CoM
    i2: float = 1.3251
    g: float = 9.81

    @property
    def weight(self) -> float:
        """Body weight, in N."""
        return (self.m1 + self.m2) * self.g

    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """M(q)."""
        c = np.cos(q[1])
        m12 = self.i2 + self.m2 * (self.c2 ** 2 + self.l1 * self.c2 * c)
        m11 = (self.i1 + self.m1 * self.c1 ** 2 + self.i2
               + self.m2 * (self.l1 ** 2 + self.c2 ** 2 + 2 * self.l1 * self.c2 * c))
        return np.array([[m11, m12], [m12, self.i2 + self.m2 * self.c2 ** 2]])

    def coriolis(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """C(q, q̇)q̇."""
        h = self.m2 * self.l1 * self.c2 * np.sin(q[1])
        return np.array([-h * (2 * v[0] * v[1] + v[1] ** 2), h * v[0] ** 2])

    def gravity(self, q: np.ndarray) -> np.ndarray:
        """g(q) = ∂V/∂q with V = g Σ m z_com."""
        s1, s12 = np.sin(q[0]), np.sin(q[0] + q[1])
        return np.array([
            -self.g * (self.m1 * self.c1 + self.m2 * self.l1) * s1 -
            self.g * self.m2 * self.c2 * s12, -self.g * self.m2 * self.c2 * s12,
        ])

    def push_torque(self, q: np.ndarray, force_x: float, link: int, r: float) -> np.ndarray:
        """Jᵀf of a horizontal force at distance r up link 1 or 2 (from its lower joint)."""
        if link == 1:
            return force_x * np.array([-r * np.cos(q[0]), 0.0])
        c12 = np.cos(q[0] + q[1])
        return force_x * np.array([-self.l1 * np.cos(q[0]) - r * c12, -r * c12])

    def acceleration(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray,
                     generalized_push: np.ndarray) -> np.ndarray:
        """q̈ from the equations of motion."""
        rhs = tau + generalized_push - self.coriolis(q, v) - self.gravity(q)
        return np.linalg.solve(self.mass_matrix(q), rhs)

    def energy(self, x: np.ndarray) -> float:
        """Kinetic plus potential energy, in J, zero potential at ankle height."""
        q1, q2, v1, v2 = x
        kinetic = 0.5 * (self.i1 + self.m1 * self.c1**2) * v1**2 + 0.5 * self.i2 * (
            v1 + v2)**2 + 0.5 * self.m2 * (self.l1**2 * v1**2 + self.c2**2 *
                                           (v1 + v2)**2 + 2 * self.l1 * self.c2 * v1 *
                                           (v1 + v2) * np.cos(q2))
        potential = self.g * (self.m1 * self.c1 * np.cos(q1) + self.m2 *
                              (self.l1 * np.cos(q1) + self.c2 * np.cos(q1 + q2)))
        return float(kinetic + potential)

    def com_x(self, q: np.ndarray) -> float:
        """Horizontal position of the whole-body CoM."""
        x1 = -self.c1 * np.sin(q[0])
        x2 = -self.l1 * np.sin(q[0]) - self.c2 * np.sin(q[0] + q[1])
        return float((self.m1 * x1 + self.m2 * x2) / (self.m1 + self.m2))


HAND = TwoLink()
HEAD_ABOVE_HIP = 0.8308


@pytest.fixture(scope='module')
def dynamics(sagittal_model: RobotModel) -> Dynamics:
    """Numeric dynamics of the sagittal model."""
    return Dynamics(sagittal_model)


def _random_states(seed: int,
                   count: int) -> list[tuple[np.ndarray, np.ndarray, np.ndarray, float]]:
    """(q, v, τ, horizontal push force) samples inside and somewhat beyond the joint ranges."""
    rng = np.random.default_rng(seed)
    return [(rng.uniform([-0.6, -2.2], [0.8, 0.6]), rng.uniform(-4.0, 4.0, 2),
             rng.uniform([-50, -157], [50, 157]), float(rng.uniform(-150.0, 150.0)))
            for _ in range(count)]


# Push points: (height above the ground, link, distance up that link from its lower joint).
PUSH_POINTS = {
    'head': (1.4918, 2, HEAD_ABOVE_HIP), 'trunk': (1.1, 2, 1.1 - 0.661), 'legs': (0.4, 1, 0.4)
}


@pytest.mark.parametrize('where', sorted(PUSH_POINTS))
def test_acceleration_matches_hand_equations(sagittal_model: RobotModel, dynamics: Dynamics,
                                             where: str) -> None:
    """Pinocchio's ABA equals the hand-derived M⁻¹(τ + Jᵀf − Cq̇ − g), with and without a push."""
    height, link, r = PUSH_POINTS[where]
    point = sagittal_model.push_point(height)
    for q, v, tau, force in _random_states(1, 20):
        for f in (0.0, force):
            expected = HAND.acceleration(q, v, tau, HAND.push_torque(q, f, link, r))
            actual = dynamics.acceleration(q, v, tau, np.array([f, 0.0, 0.0]), point)
            np.testing.assert_allclose(actual, expected, rtol=1e-9, atol=1e-9)


def test_energy_matches_hand_formula(dynamics: Dynamics) -> None:
    """Dynamics.energy equals the hand-written kinetic plus potential energy."""
    for q, v, _, _ in _random_states(2, 20):
        x = np.concatenate([q, v])
        assert dynamics.energy(x) == pytest.approx(HAND.energy(x), abs=1e-9)


def _energy_error(dynamics: Dynamics, x0: np.ndarray, dt: float, duration: float) -> float:
    """Largest |E(t) − E(0)| (hand energy) of a torque-free, push-free run of Dynamics.step."""
    x, e0, worst = x0.copy(), HAND.energy(x0), 0.0
    for _ in range(int(round(duration / dt))):
        x, _ = dynamics.step(x, np.zeros(2), np.zeros(3), None, dt)
        worst = max(worst, abs(HAND.energy(x) - e0))
    return worst


def test_energy_conservation_without_torque(dynamics: Dynamics) -> None:
    """
    A torque-free fall from a small lean conserves energy up to the integrator's O(dt) error.

    Scale: the potential-energy range of the body, 2 g (m1 c1 + m2 (l1 + c2)) ≈ 698 J, which is the
    energy the fall trades between potential and kinetic (over 2 s it swings through hanging and
    reaches ~660 J of kinetic energy, hip speeds ~25 rad/s).  Semi-implicit Euler is symplectic:
    its energy error stays bounded and is first order in dt (≈ 0.25 % of the scale at dt = 0.1 ms).
    A modelling error (say a wrong Coriolis or gravity term) would not conserve any energy and
    would show up as a drift of many percent that does not shrink with dt, so we also require
    the error to halve when dt halves.
    """
    scale = 2 * HAND.g * (HAND.m1 * HAND.c1 + HAND.m2 * (HAND.l1 + HAND.c2))
    x0 = np.array([0.05, -0.1, 0.0, 0.0])
    coarse = _energy_error(dynamics, x0, 1e-4, 2.0)
    fine = _energy_error(dynamics, x0, 5e-5, 2.0)
    assert coarse < 0.005 * scale
    assert 1.6 < coarse / fine < 2.5, (f'energy error not first order in dt: {coarse:.4f} J vs '
                                       f'{fine:.4f} J')


@pytest.fixture(scope='module')
def symbolic_forward(sagittal_model: RobotModel) -> dict[int, ca.Function]:
    """
    SymbolicModel.forward as a function (q, v, τ, force, point) -> (q̈, root wrench).

    Per push joint.
    """
    sym = SymbolicModel(sagittal_model)
    q, v, tau = ca.SX.sym('q', 2), ca.SX.sym('v', 2), ca.SX.sym('tau', 2)
    force, point = ca.SX.sym('force', 3), ca.SX.sym('point', 3)
    functions = {}
    for joint in (1, 2):
        accel, root = sym.forward(q, v, tau, {joint: sym.push_wrench(q, force, joint, point)})
        functions[joint] = ca.Function(f'forward_{joint}', [q, v, tau, force, point],
                                       [accel, root])
    return functions


def _newton_ground_force(q: np.ndarray, v: np.ndarray, a: np.ndarray,
                         force_x: float) -> np.ndarray:
    """Ground force from Newton's law: Σ m a_com = f_ground + f_push − m g ẑ (hand kinematics)."""
    def com_acc(r: float, angle: float, rate: float, accel: float) -> np.ndarray:
        # second derivative of (-r sin φ, r cos φ)
        return r * np.array([np.sin(angle) * rate ** 2 - np.cos(angle) * accel,
                             -np.cos(angle) * rate ** 2 - np.sin(angle) * accel])
    hip = com_acc(HAND.l1, q[0], v[0], a[0])
    total = (HAND.m1 * com_acc(HAND.c1, q[0], v[0], a[0])
             + HAND.m2 * (hip + com_acc(HAND.c2, q[0] + q[1], v[0] + v[1], a[0] + a[1])))
    return np.array([total[0] - force_x, 0.0, total[1] + HAND.weight])


@pytest.mark.parametrize('where', sorted(PUSH_POINTS))
def test_symbolic_forward_matches_pinocchio_with_push(sagittal_model: RobotModel,
                                                      dynamics: Dynamics,
                                                      symbolic_forward: dict[int, ca.Function],
                                                      where: str,
                                                      ) -> None:
    """The CasADi transcription gives Pinocchio's accelerations and ground wrench under a push."""
    point = sagittal_model.push_point(PUSH_POINTS[where][0])
    for q, v, tau, force in _random_states(3, 20):
        f = np.array([force, 0.0, 0.0])
        accel, root = (np.array(o).ravel()
                       for o in symbolic_forward[point.joint_id](q, v, tau, f, point.local_point))
        a = dynamics.acceleration(q, v, tau, f, point)
        reaction = dynamics.ground_reaction(q, v, a, f, point)
        np.testing.assert_allclose(accel, a, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(root[:3], reaction.force, rtol=1e-9, atol=1e-8)
        np.testing.assert_allclose(root[3:], reaction.moment, rtol=1e-9, atol=1e-8)
        np.testing.assert_allclose(reaction.force, _newton_ground_force(q, v, a, force), rtol=1e-9,
                                   atol=1e-8)


def test_ground_force_without_push_matches_newton(
    sagittal_model: RobotModel, symbolic_forward: dict[int, ca.Function],
) -> None:
    """
    Without a push, both the CasADi root wrench and Dynamics.ground_reaction obey Newton's law.

    A fresh Dynamics is used so that no earlier call has left kinematics behind in its data.
    """
    head = sagittal_model.push_point(1.4918)
    dynamics = Dynamics(sagittal_model)
    for q, v, tau, _ in _random_states(4, 10):
        zero = np.zeros(3)
        _, root = (np.array(o).ravel()
                   for o in symbolic_forward[2](q, v, tau, zero, head.local_point))
        a = dynamics.acceleration(q, v, tau, zero, None)
        expected = _newton_ground_force(q, v, a, 0.0)
        np.testing.assert_allclose(root[:3], expected, rtol=1e-9, atol=1e-8)
        np.testing.assert_allclose(
            dynamics.ground_reaction(q, v, a, zero, None).force, expected, rtol=1e-9, atol=1e-8,
            err_msg=f'Dynamics.ground_reaction at q={q}, v={v}')


def test_ground_reaction_standing_upright(sagittal_model: RobotModel) -> None:
    """
    Upright and still with no push.

    Zero torque holds it, the ground carries the weight at CoP 0.
    """
    dynamics = Dynamics(sagittal_model)
    q, zero2, zero3 = np.zeros(2), np.zeros(2), np.zeros(3)
    np.testing.assert_allclose(dynamics.static_torque(q, zero3, None), 0.0, atol=1e-12)
    np.testing.assert_allclose(dynamics.acceleration(q, zero2, zero2, zero3, None), 0.0,
                               atol=1e-12)
    reaction = dynamics.ground_reaction(q, zero2, zero2, zero3, None)
    assert reaction.normal == pytest.approx(HAND.weight, rel=1e-9)
    np.testing.assert_allclose(reaction.force[:2], 0.0, atol=1e-9)
    np.testing.assert_allclose(reaction.cop, 0.0, atol=1e-12)


@pytest.mark.parametrize('posture', [(0.0, 0.0), (0.1, -0.2), (-0.2, 0.4)])
@pytest.mark.parametrize('force_x', [0.0, 40.0, -25.0])
def test_ground_reaction_statics(sagittal_model: RobotModel, posture: tuple[float, float],
                                 force_x: float) -> None:
    """
    A posture held still by static torques against a constant head push F.

    By hand: τ = g(q) − Jᵀf; the ground force is (−F, 0, W); moments about the sole origin balance,
    so the CoP is (x_com W + z_head F) / W.
    """
    dynamics = Dynamics(sagittal_model)
    head = sagittal_model.push_point(1.4918)
    q, zero2, force = np.array(posture), np.zeros(2), np.array([force_x, 0.0, 0.0])
    tau = dynamics.static_torque(q, force, head)
    np.testing.assert_allclose(tau,
                               HAND.gravity(q) - HAND.push_torque(q, force_x, 2, HEAD_ABOVE_HIP),
                               atol=1e-9)
    a = dynamics.acceleration(q, zero2, tau, force, head)
    np.testing.assert_allclose(a, 0.0, atol=1e-9)
    reaction = dynamics.ground_reaction(q, zero2, a, force, head)
    assert reaction.normal == pytest.approx(HAND.weight, rel=1e-9)
    assert reaction.force[0] == pytest.approx(-force_x, abs=1e-8)
    assert reaction.force[1] == pytest.approx(0.0, abs=1e-12)
    head_z = HAND.l1 * np.cos(q[0]) + HEAD_ABOVE_HIP * np.cos(q[0] + q[1])
    expected_cop = (HAND.com_x(q) * HAND.weight + head_z * force_x) / HAND.weight
    assert reaction.cop[0] == pytest.approx(expected_cop, abs=1e-9)


# --- compiled rollouts against a step-by-step simulation -------------------------------------

UPRIGHT_LQR = np.array([[691.0, 156.0, 207.0, 53.0], [119.0, 140.0, 43.0, 28.0]])
"""The sanity gains of models.md: a fixed controller, independent of the code under test."""


@pytest.fixture(scope='module')
def short_factory(sagittal_model: RobotModel, optimize_config_path: Path) -> RolloutFactory:
    """Rollouts with the shipped config's settings over a 1 s horizon."""
    settings = replace(load_optimize_config(optimize_config_path).rollout, horizon=1.0)
    return RolloutFactory(sagittal_model, settings)


def _reference_rollout(model: RobotModel, factory: RolloutFactory, gains: np.ndarray,
                       profile: np.ndarray, height: float,
                       ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """
    Return the closed loop written out with Dynamics.step (states, torques, foot loads per period).

    Each control period: bounds from the foot load last measured (1.0 before the first period), τ =
    clip(−K x); the command of ``actuation_delay`` periods before (before the start: the first
    period's) is held over the substeps; the load is the ground normal force over body weight of
    the reaction computed during the period's last physics step (at the state that step starts
    from).
    """
    st = factory.settings
    dynamics = Dynamics(model)
    point = model.push_point(height)
    x, load = np.zeros(model.nx), 1.0
    states, torques, loads, commands = [x], [], [load], []
    for k in range(st.periods):
        bounds = effort_bounds(model.effort_limit, model.foot_joint_mask, load, st.cop_margin)
        commands.append(control_torque(gains, x, np.zeros(model.nx), bounds))
        tau = commands[max(k - st.actuation_delay, 0)]
        for _ in range(st.substeps):
            x_next, a = dynamics.step(x, tau, profile[:, k], point, st.physics_dt)
            reaction = dynamics.ground_reaction(x[:model.nq], x[model.nq:], a, profile[:, k],
                                                point)
            x = x_next
        load = reaction.normal / model.weight
        states.append(x)
        torques.append(tau)
        loads.append(load)
    return np.array(states).T, np.array(torques).T, np.array(loads)


@pytest.mark.parametrize('delay', [0, 1, 3])
def test_simulate_matches_step_by_step(sagittal_model: RobotModel, short_factory: RolloutFactory,
                                       delay: int) -> None:
    """
    RolloutFactory.simulate equals Dynamics.step + the same clipped control law.

    (11 N·s at the head), with the drives acting ``delay`` control periods late
    (RolloutSettings.actuation_delay).
    """
    short_factory = RolloutFactory(sagittal_model,
                                   replace(short_factory.settings, actuation_delay=delay))
    st = short_factory.settings
    head = sagittal_model.head_height()
    push = Push(PushKind.IMPULSE, 11.0, head, 0.0, start=0.05)
    profile = force_profile([push], st.control_period, st.periods)
    trajectory = short_factory.simulate(UPRIGHT_LQR, np.zeros(4), np.zeros(4), profile,
                                        sagittal_model.push_point(head))
    states, torques, loads = _reference_rollout(sagittal_model, short_factory, UPRIGHT_LQR,
                                                profile, head)
    # The test must exercise the load-scaled ankle clip, at loads other than body weight.
    clipped = np.isclose(np.abs(torques[0]), 50.0 * st.cop_margin * np.clip(loads[:-1], 0, 1),
                         rtol=0, atol=1e-9)
    assert np.any(clipped & (np.abs(loads[:-1] -
                                    1.0) > 0.01)), 'the ankle clip never acted at a reduced load'
    np.testing.assert_allclose(trajectory.time,
                               np.arange(st.periods + 1) * st.control_period, atol=1e-12)
    np.testing.assert_allclose(trajectory.states, states, rtol=0, atol=1e-6, err_msg='states')
    np.testing.assert_allclose(trajectory.torques, torques, rtol=0, atol=1e-6, err_msg='torques')
    np.testing.assert_allclose(trajectory.foot_load, loads, rtol=0, atol=1e-6,
                               err_msg='foot loads')
