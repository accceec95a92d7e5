"""
Robot profiles (core.dynamics.profile).

The files are validated, every option does what it says on the simulation, the realistic profile is
deterministic from its seed, and the nominal one changes nothing.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

from balance_ros.core.control.closed_loop import run_closed_loop
from balance_ros.core.control.lqr_tables import upright_lqr_tables
from balance_ros.core.dynamics.profile import (
    Actuation, find_profile, load_profile, MAX_MODEL_ERROR, NOMINAL, option_fields,
    perturbed_robot, RobotProfile, Sensors, with_mass_error,
)
from balance_ros.core.dynamics.rigid import GroundReaction
from balance_ros.core.dynamics.simulation import Sample, Simulation, SimulatorSettings
from balance_ros.core.errors import ConfigError
from balance_ros.core.io.interfaces import PushWrench
from balance_ros.core.io.recording import PushRequest
from balance_ros.core.model.push import PushKind
from balance_ros.core.parameters import node_settings
from factory import CASES, ModelCase, REPO, robot
import numpy as np
import pytest
import yaml

PROFILES = REPO / 'config' / 'profiles'
CASES_BY_NAME = {c.name: c for c in CASES}
MODELS = pytest.mark.parametrize('case', CASES, ids=[c.name for c in CASES])


def realistic() -> RobotProfile:
    """Return the shipped realistic profile."""
    return load_profile(PROFILES / 'realistic.yaml')


def simulation(case: ModelCase, profile: RobotProfile = NOMINAL) -> Simulation:
    """Return the model's simulator engine, with its generated parameters, under a profile."""
    model = robot(case.name)
    return Simulation(model, node_settings(SimulatorSettings, 'simulator', model, str(case.path)),
                      profile)


def drive(sim: Simulation, commands: np.ndarray, push: float = 0.0) -> list[Sample]:
    """
    Return a head push of ``push`` N in the model's plane from t = 0.

    Then one period per command (nu,).
    """
    model = sim.robot
    force, moment = PushWrench(push, model.head_height(),
                               CASES_BY_NAME[model.name].push_direction).to_wrench()
    sim.request(0.0, force, moment)
    samples = []
    for command in commands:
        sim.command(command)
        samples.append(sim.step_period())
    return samples


def commands(case: ModelCase, periods: int, seed: int = 1) -> np.ndarray:
    """Seeded efforts (periods × nu) around the upright efforts, 2 % of the effort limits."""
    sim = simulation(case)
    rest = sim.sample().effort
    rng = np.random.default_rng(seed)
    return rest + 0.02 * sim.robot.effort_limit * rng.uniform(-1.0, 1.0, (periods, sim.robot.nu))


def flat(samples: list[Sample]) -> np.ndarray:
    """Every number of the samples: positions, velocities, efforts, wrenches (periods × …)."""
    return np.array([
        np.concatenate([s.position, s.velocity, s.effort] +
                       [np.concatenate([r.force, r.moment]) for r in s.reactions.values()])
        for s in samples
    ])


def only(**options: float) -> RobotProfile:
    """Return a profile with only these options on (the realistic profile's seed)."""
    return dataclasses.replace(NOMINAL, seed=realistic().seed, **options)


# ---- the files

def test_shipped_profiles_say_what_they_are() -> None:
    """
    realistic.yaml turns every option on.

    But the sweep's signed mass error (its model error is drawn per link), each with its source;
    nominal.yaml is the ideal robot.
    """
    profile = realistic()
    assert profile.name == 'realistic' and not profile.is_nominal
    assert all(getattr(profile, f.name) > 0 for f in option_fields() if f.name != 'mass_error')
    assert profile.mass_error == 0
    assert dict(profile.sources).keys() == {f.name for f in option_fields()}
    assert profile.actuation_delay == 1 and profile.model_error == MAX_MODEL_ERROR
    nominal = load_profile(PROFILES / 'nominal.yaml')
    assert nominal.is_nominal and dataclasses.replace(nominal, name='nominal', sources=(),
                                                      seed=0) == NOMINAL


def _edit(doc: dict, path: tuple, value: object) -> None:
    for key in path[:-1]:
        doc = doc[key]
    if value is KeyError:
        del doc[path[-1]]
    else:
        doc[path[-1]] = value


@pytest.mark.parametrize(
    ('path', 'value', 'message'),
    [(('colour', ), 'red', r"unknown field\(s\) \['colour'\]"),
     (('seed', ), KeyError, r"missing field\(s\) \['seed'\]"),
     (('seed', ), -1, 'seed: -1 must be an integer >= 0'),
     (('seed', ), 1.5, 'seed: 1.5 must be an integer'),
     (('description', ), '', 'description: must be a non-empty string'),
     (('options', 'force_noise'), KeyError, r"options: missing field\(s\) \['force_noise'\]"),
     (('options', 'gravity_error'), {'value': 0, 'unit': '1', 'source': 'x'
                                     }, r"unknown field\(s\) \['gravity_error'\]"),
     (('options', 'force_noise', 'value'), -0.1,
      'options.force_noise: -0.1 must be a finite number >= 0'),
     (('options', 'force_noise', 'value'), '.25',
      "options.force_noise: '.25' must be a finite number"),
     (('options', 'velocity_noise_revolute', 'value'), True,
      'options.velocity_noise_revolute: True must be'),
     (('options', 'model_error', 'value'), 0.2,
      r'options.model_error: 0.2 must be a finite number in \[0, 0.1\]'),
     (('options', 'mass_error', 'value'), -0.15,
      r'options.mass_error: -0.15 must be a finite number in \[-0.1, 0.1\]'),
     (('options', 'mass_error'), KeyError, r"options: missing field\(s\) \['mass_error'\]"),
     (('options', 'actuation_delay', 'value'), 0.5,
      'options.actuation_delay: 0.5 must be an integer'),
     (('options', 'torque_ripple', 'unit'), 'percent',
      "options.torque_ripple.unit: 'percent' must be 'fraction'"),
     (('options', 'moment_bias', 'source'), ' ',
      'options.moment_bias.source: must say where the value comes from'),
     (('options', 'moment_bias', 'comment'), 'x',
      r"options.moment_bias: unknown field\(s\) \['comment'\]"),
     (('options', 'moment_bias'), 0.1, 'options.moment_bias: must be a mapping'), ])
def test_bad_profiles_are_refused_naming_the_file_and_field(tmp_path: Path, path: tuple,
                                                            value: object, message: str) -> None:
    """Every field is checked: unknown and missing keys, types, units, ranges, sources."""
    doc = yaml.safe_load((PROFILES / 'realistic.yaml').read_text())
    _edit(doc, path, value)
    file = tmp_path / 'bad.yaml'
    file.write_text(yaml.safe_dump(doc))
    with pytest.raises(ConfigError, match=message) as error:
        load_profile(file)
    assert str(error.value).startswith(f'{file}: ')


def test_missing_and_malformed_files_are_refused(tmp_path: Path) -> None:
    """A profile that is not there, or not YAML, is refused naming the file."""
    with pytest.raises(ConfigError, match='profile file not found'):
        load_profile(tmp_path / 'none.yaml')
    (tmp_path / 'bad.yaml').write_text('options: [1, 2\n')
    with pytest.raises(ConfigError, match='bad.yaml: not valid YAML'):
        load_profile(tmp_path / 'bad.yaml')


# ---- each option on the simulation

@MODELS
def test_nominal_profile_changes_nothing(case: ModelCase) -> None:
    """The nominal file's profile and no profile give the same run, bit for bit."""
    nominal = load_profile(PROFILES / 'nominal.yaml')
    efforts = commands(case, 30)
    assert np.array_equal(flat(drive(simulation(case), efforts, 30.0)),
                          flat(drive(simulation(case, nominal), efforts, 30.0)))


@MODELS
def test_sensor_options_change_the_readings_only(case: ModelCase) -> None:
    """
    Under sensor options alone the robot moves as without them (open loop).

    The readings are the true values with quantised, noisy positions, noisy velocities and noisy,
    biased wrenches.
    """
    profile = only(encoder_resolution_revolute=1e-3, encoder_resolution_prismatic=1e-4,
                   velocity_noise_revolute=0.02, velocity_noise_prismatic=0.002,
                   force_noise=0.5, moment_noise=0.05, force_bias=2.0, moment_bias=0.1)
    efforts = commands(case, 20)
    true, read = drive(simulation(case), efforts, 30.0), drive(simulation(case, profile), efforts,
                                                               30.0)
    quantum = profile.per_joint(robot(case.name), 'encoder_resolution')
    for t, r in zip(true, read):
        assert np.allclose(r.position / quantum, np.round(r.position / quantum), rtol=0, atol=1e-9)
        assert np.all(np.abs(r.position - t.position) <= quantum / 2 + 1e-12)
        assert not np.array_equal(r.velocity, t.velocity) and np.array_equal(r.effort, t.effort)
        for name, reaction in r.reactions.items():
            error = np.concatenate([reaction.force - t.reactions[name].force,
                                    reaction.moment - t.reactions[name].moment])
            assert np.all(np.abs(error) < np.repeat([2.0 + 5 * 0.5, 0.1 + 5 * 0.05], 3))
    assert np.array_equal([s.phase for s in true], [s.phase for s in read])


@MODELS
def test_sensor_noise_and_bias_have_the_configured_size(case: ModelCase) -> None:
    """
    Over 4000 readings: noise std within 5 % of the configured.

    The wrench offset is the sensor's bias (within the configured bound), and biases differ between
    axes and feet.
    """
    model = robot(case.name)
    profile = only(position_noise_revolute=1e-3, position_noise_prismatic=1e-4,
                   velocity_noise_revolute=0.02, velocity_noise_prismatic=0.002, force_noise=0.5,
                   moment_noise=0.05, force_bias=2.0, moment_bias=0.1)
    sensors = Sensors(model, profile)
    zero = np.zeros(model.nu)
    reactions = {c.name: GroundReaction(np.array([1.0, 2.0, 300.0]), np.array([0.1, 0.2, 0.3]))
                 for c in model.contacts}
    reads = [sensors.read(step, zero, zero, reactions) for step in range(4000)]
    positions, velocities = np.array([r[0] for r in reads]), np.array([r[1] for r in reads])
    assert np.allclose(positions.std(axis=0), profile.per_joint(model, 'position_noise'),
                       rtol=0.05)
    assert np.allclose(velocities.std(axis=0), profile.per_joint(model, 'velocity_noise'),
                       rtol=0.05)
    bound = np.repeat([2.0, 0.1], 3)
    for contact in model.contacts:
        wrench = np.array(
            [np.concatenate([r[2][contact.name].force, r[2][contact.name].moment]) for r in reads])
        offset = wrench - np.concatenate(
            [reactions[contact.name].force, reactions[contact.name].moment])
        bias = sensors.bias[contact.name]
        assert np.all(np.abs(bias) <= bound) and len(set(bias.tolist())) == 6
        assert np.allclose(offset.mean(axis=0), bias, rtol=0,
                           atol=4 * np.repeat([0.5, 0.05], 3) / np.sqrt(4000))
        assert np.allclose(offset.std(axis=0), np.repeat([0.5, 0.05], 3), rtol=0.05)
    assert np.array_equal(sensors.read(17, zero, zero, reactions)[0],
                          reads[17][0])  # a step's noise is fixed


@MODELS
def test_actuation_delay_shifts_the_command_by_exactly_one_period(case: ModelCase) -> None:
    """
    A one-period delay is the ideal robot given each command one period later.

    (the rest efforts first), bit for bit, published efforts included.
    """
    efforts = commands(case, 30)
    rest = simulation(case).sample().effort
    delayed = drive(simulation(case, only(actuation_delay=1)), efforts, 30.0)
    ideal = drive(simulation(case), np.vstack([rest, efforts[:-1]]), 30.0)
    assert np.array_equal(flat(delayed), flat(ideal))
    assert not np.array_equal(flat(delayed), flat(drive(simulation(case), efforts, 30.0)))


def test_torque_ripple_stays_within_its_bound() -> None:
    """
    The delivered effort is the commanded one times 1 ± ripple, uniformly.

    Over 4000 steps the relative error stays within the bound and its std is ripple / sqrt(3)
    within 5 %.
    """
    actuation = Actuation(only(torque_ripple=0.02), substeps=10)
    command = np.array([10.0, -50.0, 192.4])
    actuation.reset(command)
    ratios = []
    for _ in range(4000):
        held, delivered = actuation.step(command)
        assert np.array_equal(held, command)
        ratios.append(delivered / held - 1.0)
    ratios = np.array(ratios)
    assert np.all(np.abs(ratios) <= 0.02) and np.allclose(ratios.std(axis=0), 0.02 / np.sqrt(3),
                                                          rtol=0.05)


@MODELS
def test_torque_ripple_moves_the_robot_but_not_the_published_effort(case: ModelCase) -> None:
    """
    Ripple changes the motion.

    The published effort stays the commanded one (the drive's current does not see it).
    """
    efforts = commands(case, 20)
    ideal, rippled = drive(simulation(case),
                           efforts), drive(simulation(case, only(torque_ripple=0.02)), efforts)
    assert np.array_equal([s.effort for s in ideal], [s.effort for s in rippled])
    assert not np.allclose([s.position for s in ideal], [s.position
                                                         for s in rippled], rtol=0, atol=1e-12)


@MODELS
def test_model_error_scales_each_link_within_its_bound(case: ModelCase) -> None:
    """
    Each body's mass, centre-of-mass offset and rotational inertia are scaled by factors.

    Within 1 ± model_error; the kinematics and the nominal model are untouched.
    """
    model = robot(case.name)
    nominal_inertias = [(i.mass, i.lever.copy(), i.inertia.copy())
                        for i in model.pin_model.inertias]
    true = perturbed_robot(model, only(model_error=0.1))
    masses = []
    for joint, (mass, lever, inertia) in enumerate(nominal_inertias):
        perturbed = true.pin_model.inertias[joint]
        if mass == 0:
            assert perturbed.mass == 0
            continue
        masses.append(perturbed.mass / mass)
        for ratio in (perturbed.mass / mass, *(perturbed.lever[lever != 0] / lever[lever != 0]),
                      *(perturbed.inertia[inertia != 0] / inertia[inertia != 0])):
            assert 0.9 <= ratio <= 1.1
        assert np.allclose(perturbed.inertia, perturbed.inertia.T)
    assert all(m != 1.0 for m in masses) and len(set(masses)) == len(masses)
    assert [(i.mass, i.lever.tolist(), i.inertia.tolist()) for i in model.pin_model.inertias] == [
        (m, l.tolist(), i.tolist()) for m, l, i in nominal_inertias]
    assert list(true.pin_model.jointPlacements) == list(model.pin_model.jointPlacements)
    assert true.total_mass != model.total_mass
    sim = simulation(case, only(model_error=0.1))
    assert sim.robot is model and sim.true_robot.total_mass == true.total_mass
    assert perturbed_robot(model, NOMINAL) is model


@MODELS
@pytest.mark.parametrize('error', [-0.1, 0.05])
def test_mass_error_scales_every_link_by_the_same_signed_factor(case: ModelCase,
                                                                error: float) -> None:
    """
    Every body's mass and rotational inertia are 1 + error times the model's.

    Its centre of mass unchanged; on top of model_error's draws, which it leaves as they were; the
    same each time.
    """
    model = robot(case.name)
    scaled = perturbed_robot(model, with_mass_error(NOMINAL, error))
    drawn = perturbed_robot(model, only(model_error=0.1))
    both = perturbed_robot(model, with_mass_error(only(model_error=0.1), error))
    for base, perturbed in ((model, scaled), (drawn, both)):
        for joint in range(1, model.pin_model.njoints):
            nominal, inertia = base.pin_model.inertias[joint], perturbed.pin_model.inertias[joint]
            assert inertia.mass == pytest.approx((1 + error) * nominal.mass, rel=1e-12)
            assert np.array_equal(inertia.lever, nominal.lever)
            assert np.allclose(inertia.inertia, (1 + error) * nominal.inertia, rtol=1e-12, atol=0)
    assert scaled.total_mass == pytest.approx((1 + error) * model.total_mass, rel=1e-12)
    again = perturbed_robot(model, with_mass_error(NOMINAL, error))
    assert [i.mass
            for i in again.pin_model.inertias] == [i.mass for i in scaled.pin_model.inertias]


def test_signed_mass_error_is_named_and_validated() -> None:
    """
    with_mass_error names the profile after its base and the error.

    And refuses |error| > 10 %.
    """
    profile = with_mass_error(realistic(), -0.05)
    assert profile.name == 'realistic, mass -5%' and profile.mass_error == -0.05
    assert dataclasses.replace(profile, mass_error=0.0, name='realistic') == realistic()
    assert not with_mass_error(NOMINAL, 0.1).is_nominal and with_mass_error(NOMINAL,
                                                                            0.0).is_nominal
    with pytest.raises(ConfigError,
                       match=r'options.mass_error: 0.2 must be a finite number in \[-0.1, 0.1\]'):
        with_mass_error(NOMINAL, 0.2)


def test_profiles_are_found_by_name_or_path(tmp_path: Path) -> None:
    """
    A name is a file of the profiles directory, a path a file anywhere.

    Anything else is refused naming it and the shipped profiles.
    """
    assert find_profile('realistic', PROFILES) == realistic()
    assert find_profile(str(PROFILES / 'nominal.yaml'), tmp_path).is_nominal
    with pytest.raises(ConfigError,
                       match=r"unknown robot profile 'realistik'.*\(nominal, realistic\)"):
        find_profile('realistik', PROFILES)


@MODELS
def test_model_error_changes_the_reactions(case: ModelCase) -> None:
    """
    The feet carry the simulated robot, not the model.

    At rest their normal forces differ from the ideal robot's by more than 0.1 %.
    """
    def normal(profile: RobotProfile) -> float:
        return sum(r.normal for r in simulation(case, profile).sample().reactions.values())

    assert abs(normal(only(model_error=0.1)) - normal(NOMINAL)) > 1e-3 * normal(NOMINAL)


# ---- determinism

@MODELS
def test_a_profile_run_is_fixed_by_its_seed(case: ModelCase) -> None:
    """Same seed, same run bit for bit; another seed, another run."""
    efforts = commands(case, 20)
    first = flat(drive(simulation(case, realistic()), efforts, 30.0))
    assert np.array_equal(first, flat(drive(simulation(case, realistic()), efforts, 30.0)))
    other = dataclasses.replace(realistic(), seed=realistic().seed + 1)
    assert not np.allclose(first, flat(drive(simulation(case, other), efforts, 30.0)))


@MODELS
def test_offline_twin_under_the_realistic_profile_is_deterministic(case: ModelCase) -> None:
    """
    The offline chain (estimator, scheduler and law on the upright LQR tables).

    Under the realistic profile, twice: identical traces; and not those of the ideal robot.
    """
    model = robot(case.name)
    tables = upright_lqr_tables(model)
    requests = (PushRequest.of(int(0.2e9),
                               PushWrench(10.0, model.head_height(), case.push_direction)),
                PushRequest.of(int(0.4e9), PushWrench(0.0, model.head_height(),
                                                      case.push_direction)))

    def run(profile: RobotProfile) -> np.ndarray:
        result = run_closed_loop(model, tables[PushKind.IMPULSE], tables[PushKind.CONSTANT],
                                 requests, 0.6, profile=profile)
        return np.hstack(
            [result.positions, result.velocities, result.torques, result.estimated_force])

    first = run(realistic())
    assert first.shape[0] == round(0.6 / model.spec.control_period)
    assert np.array_equal(first, run(realistic()))
    assert not np.allclose(first, run(NOMINAL))
