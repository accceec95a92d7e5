"""
The contact-set core over every shipped model.

Model files, constrained dynamics, impacts, statics and the LQR on the constraint manifold (one
parametrised test per generic path).
"""
from __future__ import annotations

from dataclasses import replace
import math

from balance_ros.core.control.contact_loop import judge_contact_run, run_contact_loop
from balance_ros.core.dynamics.contact import ContactDynamics
from balance_ros.core.errors import ConfigError, EquilibriumError, ModelError
from balance_ros.core.model.contact_robot import load_robot
from balance_ros.core.model.push import direction_vector, force_profile, Push, PushKind
from balance_ros.core.model.spec import load_spec, UPRIGHT_EFFORTS
from balance_ros.core.optimization.constrained_lqr import (
    linearize, lqr_gains, motion_basis, spectral_radius,
)
from balance_ros.core.optimization.statics import LEAN_LIMIT_MARGIN, Statics
from factory import CASES, ModelCase, robot
import numpy as np
import pinocchio as pin
import pytest

GRAVITY = 9.81


@pytest.fixture(params=CASES, ids=[c.name for c in CASES])
def case(request: pytest.FixtureRequest) -> ModelCase:
    return request.param


def test_model_file_loads(case: ModelCase) -> None:
    """Joint order, sizes, mass and head height are the model's (shared/models.md)."""
    r = robot(case.name)
    assert r.joint_names == case.joints
    assert (r.nu, r.nx) == (len(case.joints), 2 * len(case.joints))
    assert r.state_names[: r.nu] == tuple(f'{j}.position' for j in case.joints)
    assert r.total_mass == pytest.approx(case.mass, abs=1e-9)
    assert r.head_height() == pytest.approx(case.head_height, abs=1e-9)
    assert r.push_point(r.head_height()).height == pytest.approx(case.head_height)


def test_standing_degrees_of_freedom(case: ModelCase) -> None:
    """
    The feet close the chain: the lateral model keeps 4 of its 7 joints' freedoms.

    The 3-D model 7 of its 13, the bolted sagittal 2.
    """
    r = robot(case.name)
    dynamics = ContactDynamics(r)
    assert motion_basis(dynamics, dynamics.standing_state()).shape == (r.nv, case.standing_dof)


def test_feet_bear_the_weight_at_rest(case: ModelCase) -> None:
    """Upright, the standing efforts hold the robot still and the feet share its weight equally."""
    r = robot(case.name)
    statics = Statics(r)
    up = statics.upright
    tau = statics.dynamics.generalized_force(up.state.q, up.state.v, up.efforts, np.zeros(3), None)
    acceleration, phase, wrenches = statics.dynamics.solve(up.state, tau)
    assert np.max(np.abs(acceleration)) < 1e-6
    assert phase.phase == r.all_contacts
    normals = np.array([wrenches[c.name][2] for c in r.contacts])
    assert normals.sum() == pytest.approx(r.weight, rel=1e-9)
    np.testing.assert_allclose(normals, r.weight / len(r.contacts), rtol=1e-9)
    expected = np.zeros(r.nu)
    for joint, effort in case.rest_efforts:
        expected[r.joint_names.index(joint)] = effort
    unsprung = r.stiffness == 0
    np.testing.assert_allclose(up.efforts[unsprung], expected[unsprung], rtol=1e-9, atol=1e-9)


def test_load_response_gives_the_loads_an_effort_change_leaves(case: ModelCase) -> None:
    """
    Upright, each foot's normal force under changed efforts is its load response's prediction.

    (the constrained dynamics at a fixed state, solved again), for a change of every effort. The
    sagittal model's straight upright posture gives a zero response (no effort accelerates its
    mass vertically there); the lateral knees' forces and the 3-D bent knees move the loads.
    """
    r = robot(case.name)
    statics = Statics(r)
    up = statics.upright
    response = statics.dynamics.load_response(up.state, up.efforts)
    assert response.shape == (len(r.contacts), r.nu)

    def normals(efforts: np.ndarray) -> np.ndarray:
        tau = statics.dynamics.generalized_force(up.state.q, up.state.v, efforts, np.zeros(3),
                                                 None)
        _, _, wrenches = statics.dynamics.solve(up.state, tau)
        return np.array([wrenches[c.name][2] for c in r.contacts])

    change = np.random.default_rng(7).uniform(-5.0, 5.0, r.nu)
    np.testing.assert_allclose(normals(up.efforts + change),
                               normals(up.efforts) + response @ change, rtol=1e-9, atol=1e-6)
    assert (np.abs(response @ change).max() > 0.1) == (case.name != 'sagittal')


def test_constraints_hold_over_a_pushed_rollout(case: ModelCase) -> None:
    """
    Under the upright LQR and a push.

    The feet stay on their anchors (Baumgarte keeps drift tiny).
    """
    r = robot(case.name)
    statics = Statics(r)
    gains = lqr_gains(statics.dynamics, statics.upright, np.zeros(3), None)
    push = Push(PushKind.IMPULSE, 4.0, r.head_height(), case.push_direction)
    profile = force_profile([push], r.spec.control_period, int(round(1.5 / r.spec.control_period)))
    state, point = statics.upright.state, r.push_point(push.height)
    worst = 0.0
    for k in range(profile.shape[1]):
        x = r.controller_state(state.q, state.v)
        u = statics.upright.efforts - gains @ x
        for _ in range(r.spec.substeps):
            result = statics.dynamics.step(state, u, profile[:, k], point, r.spec.physics_dt)
            assert result.state.phase == r.all_contacts
            state = result.state
        worst = max(worst, statics.dynamics.constraint_residual(state))
    assert worst < 1e-6


def test_energy_is_conserved_without_efforts_or_damping(case: ModelCase) -> None:
    """
    Zero efforts, springs without dampers, welded feet.

    Kinetic + potential + spring energy is conserved up to the integrator's first-order error (it
    halves with the step), while the dampers of a damped model dissipate far more.
    """
    r = robot(case.name)
    undamped = ContactDynamics(replace(r, damping=np.zeros(r.nu)))
    start = undamped.standing_state()
    basis = motion_basis(undamped, start)
    # a random velocity projected onto the motions the welded feet allow: the projector, unlike the
    # basis, does not depend on how LAPACK picks a null-space basis (a basis-weighted draw changed
    # with the library build); this draw keeps the feet down for the damped model too (with others
    # a lateral knee moves fast enough that its 5000 N·s/m damper pulls the feet off at once)
    velocity = basis @ np.linalg.pinv(basis) @ np.random.default_rng(3).normal(
        scale=0.05, size=basis.shape[0])

    def drift(dynamics: ContactDynamics, dt: float) -> tuple[float, float]:
        state = replace(start, v=velocity)
        energy0, potential0 = dynamics.energy(state.q,
                                              state.v), dynamics.energy(state.q, 0 * state.v)
        worst = exchanged = 0.0
        for _ in range(int(round(0.2 / dt))):
            result = dynamics.step(state, np.zeros(r.nu), np.zeros(3), None, dt)
            assert not result.events
            state = result.state
            worst = max(worst, abs(dynamics.energy(state.q, state.v) - energy0))
            exchanged = max(exchanged, abs(dynamics.energy(state.q, 0 * state.v) - potential0))
        return worst, exchanged

    coarse, exchanged = drift(undamped, 1e-4)
    fine, _ = drift(undamped, 5e-5)
    assert exchanged > 1e-3
    assert coarse < 2e-3 * exchanged
    assert fine < 0.6 * coarse
    if np.any(r.damping > 0):
        damped, _ = drift(ContactDynamics(r), 1e-4)
        assert damped > 10 * coarse


def test_impact_keeps_the_momentum_the_feet_do_not_take(case: ModelCase) -> None:
    """
    A rigid impact of the feet stops them (J v⁺ = 0).

    Leaves the generalised momentum along every motion the feet allow unchanged (Nᵀ M (v⁺ − v⁻) =
    0) and does not create kinetic energy.
    """
    r = robot(case.name)
    dynamics = ContactDynamics(r)
    start = dynamics.standing_state()
    v_before = np.random.default_rng(2).normal(scale=0.3, size=r.nv)
    v_after, impulses = dynamics.impact(start.q, v_before, start.phase, start.anchors)
    jacobian = dynamics.contact_jacobian(start.q, start.phase)
    assert np.max(np.abs(jacobian @ v_after)) < 1e-6
    mass = pin.crba(r.pin_model, r.pin_model.createData(), start.q)
    mass = np.triu(mass) + np.triu(mass, 1).T
    basis = motion_basis(dynamics, start)
    assert np.max(np.abs(
        basis.T @ mass @ (v_after - v_before))) < 1e-6 * np.max(np.abs(mass @ v_before))
    assert 0.5 * v_after @ mass @ v_after <= 0.5 * v_before @ mass @ v_before
    assert max(np.max(np.abs(w)) for w in impulses.values()) > 0.1


def test_lqr_stabilises_upright(case: ModelCase) -> None:
    """The manifold LQR is nu × nx and makes the linearised standing loop stable."""
    r = robot(case.name)
    statics = Statics(r)
    gains = lqr_gains(statics.dynamics, statics.upright, np.zeros(3), None)
    assert gains.shape == (r.nu, r.nx)
    lin = linearize(statics.dynamics, statics.upright, np.zeros(3), None, r.spec.physics_dt,
                    r.spec.substeps)
    assert spectral_radius(lin, gains) < 1.0
    assert spectral_radius(lin, np.zeros_like(gains)) >= 1.0  # standing unassisted is not stable


def test_lean_into_a_constant_push_is_static(case: ModelCase) -> None:
    """
    Under a constant head push the lean holds still with the upright efforts.

    The feet stay put.
    """
    r = robot(case.name)
    statics = Statics(r)
    force = 15.0 * direction_vector(case.push_direction)
    point = r.push_point(r.head_height())
    lean = statics.lean(force, point)
    tau = statics.dynamics.generalized_force(lean.state.q, lean.state.v, lean.efforts, force,
                                             point)
    acceleration, _, wrenches = statics.dynamics.solve(lean.state, tau)
    assert np.max(np.abs(acceleration)) < 1e-6
    assert np.max(np.abs(lean.desired[: r.nu])) > 0.01
    horizontal = sum(w[:2] for w in wrenches.values())
    np.testing.assert_allclose(horizontal, -force[:2], atol=1e-6)
    assert statics.dynamics.constraint_residual(lean.state) < 1e-9


def test_3d_lean_keeps_the_standing_efforts_while_it_can() -> None:
    """
    The 3-D model's lean (least_effort_change).

    Under 15 N forward at the head it is the lean that holds the standing efforts; under 45 N,
    where that lean takes the hips past their limits, it changes the efforts, and the posture
    is still static and feasible: each foot inside the physical criterion, every effort within
    its limit, every joint LEAN_LIMIT_MARGIN inside its limits.
    """
    r = robot('3d')
    statics = Statics(r)
    point = r.push_point(r.head_height())
    small = statics.lean(15.0 * direction_vector(0.0), point)
    np.testing.assert_allclose(small.efforts, statics.upright.efforts, atol=1e-4)
    holding = Statics(replace(r, spec=replace(r.spec, lean=UPRIGHT_EFFORTS)))
    np.testing.assert_allclose(holding.lean(15.0 * direction_vector(0.0), point).desired,
                               small.desired, atol=1e-5)
    force = 45.0 * direction_vector(0.0)
    with pytest.raises(EquilibriumError, match='hip_pitch'):
        holding.lean(force, point)
    large = statics.lean(force, point)
    assert np.linalg.norm(large.efforts - statics.upright.efforts) > 0.1
    tau = statics.dynamics.generalized_force(large.state.q, large.state.v, large.efforts, force,
                                             point)
    acceleration, phase, wrenches = statics.dynamics.solve(large.state, tau)
    assert np.max(np.abs(acceleration)) < 1e-6 and phase.phase == r.all_contacts
    for contact in r.contacts:
        fx, fy, fz, mx, my, _ = wrenches[contact.name]
        sole = contact.spec
        assert fz > 0 and math.hypot(fx, fy) <= sole.friction * fz
        assert abs(my) <= sole.half_length * fz and abs(mx) <= sole.half_width * fz
    assert np.all(np.abs(large.efforts) <= r.effort_limit)
    joints = large.desired[: r.nu]
    assert np.all(joints >= r.position_lower + LEAN_LIMIT_MARGIN - 1e-6)
    assert np.all(joints <= r.position_upper - LEAN_LIMIT_MARGIN + 1e-6)


def test_lean_beyond_the_limits_is_refused(case: ModelCase) -> None:
    """
    A head push above body weight has no lean.

    (the 3-D model's least-effort-change lean holds 400 N forward, lying back against it; 600 N
    exceeds its friction, μ × weight).
    """
    r = robot(case.name)
    with pytest.raises(EquilibriumError, match='leaves the limits|no statically feasible lean'):
        Statics(r).lean(600.0 * direction_vector(case.push_direction),
                        r.push_point(r.head_height()))


def test_sagittal_contact_model_reproduces_the_fixed_base_model(sagittal_model) -> None:
    """
    The bolted sagittal foot as a contact gives the fixed-base model's dynamics.

    Lean and LQR (shared/models.md: K ≈ [[691, 156, 207, 53], [119, 140, 43, 28]]).
    """
    from balance_ros.core.dynamics.rigid import Dynamics
    from balance_ros.core.optimization.equilibrium import equilibrium
    r = robot('sagittal')
    statics = Statics(r)
    dynamics, fixed = statics.dynamics, Dynamics(sagittal_model)
    rng = np.random.default_rng(3)
    point = r.push_point(1.1)
    force = np.array([30.0, 0.0, 0.0])
    for _ in range(5):
        joints, velocity, tau = rng.normal(scale=0.2, size=2), rng.normal(size=2), rng.normal(
            scale=20, size=2)
        state = replace(dynamics.standing_state(joints), v=r.full_configuration(np.zeros(2)) * 0)
        state = replace(state, v=_joint_velocity(r, velocity))
        generalized = dynamics.generalized_force(state.q, state.v, tau, force, point)
        acceleration, _, wrenches = dynamics.solve(state, generalized)
        expected = fixed.acceleration(joints, velocity, tau, force, sagittal_model.push_point(1.1))
        np.testing.assert_allclose(acceleration[r.v_index], expected, atol=1e-6)
        reaction = fixed.ground_reaction(joints, velocity, expected, force,
                                         sagittal_model.push_point(1.1))
        np.testing.assert_allclose(wrenches['foot'][:3], reaction.force, atol=1e-5)
    lean = statics.lean(force, r.push_point(r.head_height()))
    np.testing.assert_allclose(
        lean.desired[:2],
        equilibrium(sagittal_model, force,
                    sagittal_model.push_point(sagittal_model.head_height())), atol=1e-9)
    gains = lqr_gains(dynamics, statics.upright, np.zeros(3), None)
    np.testing.assert_allclose(gains, [[690.9, 155.8, 206.1, 52.7], [119.2, 139.9, 42.5, 27.4]],
                               atol=0.06)


def _joint_velocity(r, joint_velocity: np.ndarray) -> np.ndarray:
    v = np.zeros(r.nv)
    v[r.v_index] = joint_velocity
    return v


def test_lateral_foot_lifts_and_lands() -> None:
    """
    A sideways head impulse under the upright LQR lifts the far foot.

    It lands again, levelled, with a rigid impact; no foot ever sinks into the ground.
    """
    r = robot('lateral')
    statics = Statics(r)
    dynamics = statics.dynamics
    gains = lqr_gains(dynamics, statics.upright, np.zeros(3), None)
    push = Push(PushKind.IMPULSE, 7.0, r.head_height(), -np.pi / 2)  # towards +y (the left)
    profile = force_profile([push], r.spec.control_period, 4000)
    run = run_contact_loop(dynamics, gains, np.zeros(r.nx), statics.upright.efforts, profile,
                           r.push_point(push.height), statics.upright.state, 0.95)
    names = [event for _, event in run.events]
    assert names[0] == 'lift_off:right_foot'
    assert 'touchdown:right_foot' in names
    assert run.phases[-1] == r.all_contacts
    assert any(phase == frozenset({'left_foot'}) for phase in run.phases)
    verdict = judge_contact_run(r, run)
    assert verdict.paper and not verdict.physical and 'right_foot: lift_off' in verdict.reason
    # a smaller push keeps both feet down
    small = force_profile([Push(PushKind.IMPULSE, 3.0, r.head_height(), -np.pi / 2)],
                          r.spec.control_period, 600)
    calm = run_contact_loop(dynamics, gains, np.zeros(r.nx), statics.upright.efforts, small,
                            r.push_point(push.height), statics.upright.state, 0.95)
    assert calm.events == () and all(p == r.all_contacts for p in calm.phases)


def test_touchdown_never_lets_a_foot_sink() -> None:
    """A foot dropped from above lands with its sole at the ground and stays there."""
    r = robot('lateral')
    dynamics = ContactDynamics(r)
    start = dynamics.standing_state()
    lifted = replace(start, phase=frozenset({'left_foot'}), anchors=start.anchors[:1])
    q = lifted.q.copy()
    right_hip = r.joint_names.index('right_hip')
    q[r.q_index[right_hip]] = 0.02   # swing the right leg up a little
    state = replace(lifted, q=q)
    statics = Statics(r)
    gains = lqr_gains(statics.dynamics, statics.upright, np.zeros(3), None)
    lowest, landed = np.inf, False
    for _ in range(600):
        x = r.controller_state(state.q, state.v)
        result = dynamics.step(state, statics.upright.efforts - gains @ x, np.zeros(3), None,
                               r.spec.physics_dt)
        state = result.state
        landed |= 'touchdown:right_foot' in result.events
        lowest = min(lowest, dynamics.foot_placement(state.q, 'right_foot').translation[2])
    assert landed and state.phase == r.all_contacts
    assert lowest > -1e-3


@pytest.mark.parametrize(
    'edit, message', [(lambda d: d.pop('contacts'), 'missing field'),
                      (lambda d: d['contacts'][0].update(friction=-1), 'friction'),
                      (lambda d: d['joints'].append('elbow'), 'cost.state_weight'),
                      (lambda d: d['springs'].update(elbow={'stiffness': 1, 'damping': 0}),
                       'not a controlled joint'),
                      (lambda d: d['control'].update(physics_dt=0.003), 'integer multiple'),
                      (lambda d: d['push'].update(contact='nose'), 'push.contact'),
                      (lambda d: d['base']['joints'][0].update(axis=[1, 1, 0]), 'unit vector'), ])
def test_bad_model_files_are_named(tmp_path, edit, message) -> None:
    import yaml
    source = CASES[1].path
    doc = yaml.safe_load(source.read_text())
    doc['urdf'] = str((source.parent / doc['urdf']).resolve())
    edit(doc)
    bad = tmp_path / 'bad.yaml'
    bad.write_text(yaml.safe_dump(doc))
    with pytest.raises(ConfigError, match=message) as info:
        load_spec(bad)
    assert str(bad) in str(info.value)


def test_model_file_and_urdf_must_agree(tmp_path) -> None:
    import yaml
    source = CASES[1].path
    doc = yaml.safe_load(source.read_text())
    doc['urdf'] = str((source.parent / doc['urdf']).resolve())
    doc['contacts'][0]['frame'] = 'left_toe'
    bad = tmp_path / 'bad.yaml'
    bad.write_text(yaml.safe_dump(doc))
    with pytest.raises(ModelError, match="no frame 'left_toe'"):
        load_robot(bad)
