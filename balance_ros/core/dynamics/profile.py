"""
Robot profiles (``config/profiles/*.yaml``): how far the simulated robot is from the ideal one.

A profile names each imperfection of a real robot with its value, unit and source: joint encoder
quantisation and noise, velocity noise, F/T sensor noise and bias, actuation delay, torque ripple,
and the model-parameter error of the simulated robot (its link masses, centres of mass and inertias
off from the model that the estimator, scheduler and controller use: drawn per link, or one signed
mass error of every link, as the mass-error sweep of ``balance-report`` sets it).  Everything drawn
at random comes from numpy Generators seeded by the profile's ``seed`` (one stream per concern, so
turning one option off leaves the others' draws unchanged): a profile run is deterministic.

:data:`NOMINAL` (every option zero) is the ideal robot; :class:`Simulation` under it is
bit-identical to a simulation without a profile.  Every field is validated on load; errors name
the file and the field.
"""  # noqa: A005
# A005 (module name "profile" as the stdlib's): the name is balance_ros.core.dynamics.profile,
# always imported by that full name, so it shadows nothing; renaming it would rename the API.

from __future__ import annotations

from collections import deque
import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from balance_ros.core.dynamics.rigid import GroundReaction
from balance_ros.core.errors import ConfigError
from balance_ros.core.model.contact_robot import ContactRobot
from balance_ros.core.model.spec import checked_mapping, read_yaml
from balance_ros.core.settings import NON_NEGATIVE, Range
import numpy as np
import pinocchio as pin

MODEL_STREAM, BIAS_STREAM, NOISE_STREAM, RIPPLE_STREAM = range(4)
"""Generator streams of a profile: ``numpy.random.default_rng([seed, stream])``."""

MAX_MODEL_ERROR = 0.1
"""Largest model-parameter error (fraction) a profile may ask for."""


def option(unit: str, doc: str, within: Range = NON_NEGATIVE) -> Any:
    """
    Return a profile field: its unit (as the file must state it), documentation and range.

    Default 0.
    """
    return dataclasses.field(default=0, metadata={'unit': unit, 'doc': doc, 'range': within})


@dataclass(frozen=True)
class RobotProfile:
    """
    A validated profile.

    Revolute and prismatic joints have their own encoder and velocity figures (rad and m); a zero
    turns its option off.
    """

    encoder_resolution_revolute: float = option(
        'rad', 'joint position quantum: readings are whole multiples')
    encoder_resolution_prismatic: float = option('m',
                                                 'joint position quantum of a prismatic joint')
    position_noise_revolute: float = option(
        'rad', 'std of the white noise added to a joint position '
        '(before quantisation)')
    position_noise_prismatic: float = option('m', 'std of the position noise of a prismatic joint')
    velocity_noise_revolute: float = option('rad/s', 'std of the white noise on a joint velocity')
    velocity_noise_prismatic: float = option('m/s',
                                             'std of the velocity noise of a prismatic joint')
    force_noise: float = option(
        'N', "std of the white noise on each force axis of a foot's F/T reading")
    moment_noise: float = option(
        'N*m', "std of the white noise on each moment axis of a foot's F/T reading")
    force_bias: float = option(
        'N', "largest constant offset of each force axis of a foot's F/T sensor "
        '(drawn once per sensor and axis, uniform)')
    moment_bias: float = option(
        'N*m', "largest constant offset of each moment axis of a foot's F/T sensor")
    actuation_delay: int = option('periods', 'control periods between a command and its effect',
                                  Range(0, 1000))
    torque_ripple: float = option(
        'fraction', 'largest relative error of the delivered effort, drawn '
        'uniformly per joint each physics step', Range(0.0, 0.5))
    model_error: float = option(
        'fraction', "largest relative error of each link's mass, centre-of-mass "
        'offset and rotational inertia in the simulated robot', Range(0.0, MAX_MODEL_ERROR))
    mass_error: float = option(
        'fraction', "signed error of every link's mass in the simulated robot: each link's "
        "mass and rotational inertia are 1 + mass_error times the model's, its "
        'centre of mass unchanged (a uniformly denser or lighter link)',
        Range(-MAX_MODEL_ERROR, MAX_MODEL_ERROR))
    seed: int = 0
    name: str = 'nominal'
    sources: tuple[tuple[str, str], ...] = ()
    """(option, where its value comes from), as the file states them."""

    def __post_init__(self) -> None:
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ConfigError(f'seed: {self.seed!r} must be an integer >= 0')
        for field in option_fields():
            value, integer = getattr(self, field.name), field.type in (int, 'int')
            within: Range = field.metadata['range']
            if not within.contains(value, integer):
                raise ConfigError(
                    f'options.{field.name}: {value!r} must be '
                    f"{'an integer' if integer else 'a finite number'} {within} "
                    f"({field.metadata['unit']})")

    @property
    def is_nominal(self) -> bool:
        """Whether every option is off (the ideal robot)."""
        return all(getattr(self, f.name) == 0 for f in option_fields())

    @property
    def noisy_readings(self) -> bool:
        """Whether its joint readings are noisy: any position or velocity noise or quantisation."""
        return any(getattr(self, f'{figure}_{kind}')
                   for figure in ('position_noise', 'velocity_noise', 'encoder_resolution')
                   for kind in ('revolute', 'prismatic'))

    def rng(self, stream: int) -> np.random.Generator:
        """Return the generator of one stream (``*_STREAM``), fresh from the seed."""
        return np.random.default_rng([self.seed, stream])

    def per_joint(self, robot: ContactRobot, figure: str) -> np.ndarray:
        """
        Return a joint figure (nu,) per controlled joint of the robot.

        The figure is ``encoder_resolution``, ``position_noise`` or ``velocity_noise``: its
        ``_prismatic`` option where the joint is prismatic.
        """
        return np.where(robot.prismatic, getattr(self, f'{figure}_prismatic'),
                        getattr(self, f'{figure}_revolute'))


def option_fields() -> tuple[dataclasses.Field, ...]:
    """
    Return the fields of :class:`RobotProfile` that are options (those with a unit).

    In file order.
    """
    return tuple(f for f in dataclasses.fields(RobotProfile) if 'unit' in f.metadata)


NOMINAL = RobotProfile()
"""The ideal robot: every option off."""


def with_mass_error(profile: RobotProfile, error: float) -> RobotProfile:
    """
    ``profile`` with the signed uniform mass error ``error``.

    (fraction; ConfigError outside ± MAX_MODEL_ERROR), named after both, e.g. 'nominal, mass -5%'.
    """
    return dataclasses.replace(profile, mass_error=error,
                               name=f'{profile.name}, mass {error:+.0%}')


def perturbed_robot(robot: ContactRobot, profile: RobotProfile) -> ContactRobot:
    """
    Return the robot with each link's mass.

    centre-of-mass offset (its vector in the link frame) and rotational inertia about the centre of
    mass scaled by its own factor, uniform in 1 ± ``model_error`` (three factors per joint body,
    drawn in joint order from the model stream), and then its mass and rotational inertia by 1 +
    ``mass_error``; the robot itself when both errors are zero. Kinematics, limits and contacts are
    unchanged.
    """
    if profile.model_error == 0 and profile.mass_error == 0:
        return robot
    rng = profile.rng(MODEL_STREAM)
    model = pin.Model(robot.pin_model)
    uniform = np.array([1.0 + profile.mass_error, 1.0, 1.0 + profile.mass_error])
    for joint in range(1, model.njoints):
        mass, lever, rotational = uniform * (1.0 + profile.model_error * rng.uniform(-1.0, 1.0, 3))
        inertia = model.inertias[joint]
        model.inertias[joint] = pin.Inertia(inertia.mass * mass, inertia.lever * lever,
                                            inertia.inertia * rotational)
    return dataclasses.replace(robot, pin_model=model)


class Sensors:
    """
    What a profile's sensors read: joint encoders and tachometers, and every foot's F/T sensor.

    The noise of a reading depends only on the seed and the physics step it is taken at (its own
    generator, ``[seed, NOISE_STREAM, step]``), so reading twice at a step gives the same values
    and the readings do not depend on how often anyone looked.  Under :data:`NOMINAL` a reading
    is the true value itself.
    """

    def __init__(self, robot: ContactRobot, profile: RobotProfile) -> None:
        self.profile = profile
        self._quantum = profile.per_joint(robot, 'encoder_resolution')
        self._position_noise = profile.per_joint(robot, 'position_noise')
        self._velocity_noise = profile.per_joint(robot, 'velocity_noise')
        self._wrench_noise = np.repeat([profile.force_noise, profile.moment_noise], 3)
        rng = profile.rng(BIAS_STREAM)
        scale = np.repeat([profile.force_bias, profile.moment_bias], 3)
        self.bias = {c.name: scale * rng.uniform(-1.0, 1.0, 6) for c in robot.contacts}
        """Each foot's constant F/T offset (6,: force N, moment N·m; foot frame)."""

    def read(
        self, step: int, position: np.ndarray, velocity: np.ndarray,
        reactions: dict[str, GroundReaction]
    ) -> tuple[np.ndarray, np.ndarray, dict[str, GroundReaction]]:
        """
        Joint positions and velocities (nu,) and the feet's wrenches as read at a physics step.

        Positions with noise, then quantised; velocities with noise; wrenches with noise and bias.
        """
        if self.profile.is_nominal:
            return position, velocity, reactions
        rng = np.random.default_rng([self.profile.seed, NOISE_STREAM, step])
        position = position + self._position_noise * rng.standard_normal(position.shape)
        quantum = np.where(self._quantum > 0, self._quantum, 1.0)
        position = np.where(self._quantum > 0, np.round(position / quantum) * quantum, position)
        velocity = velocity + self._velocity_noise * rng.standard_normal(velocity.shape)
        readings = {}
        for name, reaction in reactions.items():
            wrench = (np.concatenate([reaction.force, reaction.moment]) + self.bias[name]
                      + self._wrench_noise * rng.standard_normal(6))
            readings[name] = GroundReaction(wrench[:3], wrench[3:])
        return position, velocity, readings


class Actuation:
    """
    The drives of a profile.

    The command takes effect ``actuation_delay`` control periods after it is given (a delay
    line of physics steps) and is delivered with torque ripple, a relative error uniform in
    ± ``torque_ripple`` per joint and physics step (the ripple stream).
    """

    def __init__(self, profile: RobotProfile, substeps: int) -> None:
        self.profile = profile
        self._steps = profile.actuation_delay * substeps
        self._rng = profile.rng(RIPPLE_STREAM)
        self._line: deque[np.ndarray] = deque()

    def reset(self, effort: np.ndarray) -> None:
        """Every command in the delay line is this effort (nu,), as at rest."""
        self._line = deque([effort] * self._steps)

    def step(self, command: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """
        For one physics step under this command (nu,).

        The effort the drives are commanded (the command of the delay ago) and the effort they
        deliver (with ripple).
        """
        self._line.append(command)
        held = self._line.popleft()
        if self.profile.torque_ripple == 0:
            return held, held
        return held, held * (1.0 +
                             self.profile.torque_ripple * self._rng.uniform(-1.0, 1.0, held.shape))


def find_profile(name: str, directory: Path) -> RobotProfile:
    """
    Return the profile ``name``.

    A file path, or the name of a file ``<name>.yaml`` in ``directory`` (ConfigError naming it and
    the profiles there when it is neither).
    """
    path = Path(name)
    if not path.is_file():
        path = directory / f'{name}.yaml'
    if not path.is_file():
        known = ', '.join(sorted(p.stem for p in directory.glob('*.yaml'))) or 'none'
        raise ConfigError(
            f'unknown robot profile {name!r}: not a file, nor one of {directory} ({known})')
    return load_profile(path)


def load_profile(path: str | Path) -> RobotProfile:
    """
    Read and validate a profile file (ConfigError naming the file and the field).

    The file holds ``name``, ``description``, ``seed`` and ``options``: every option of
    :class:`RobotProfile` once, each a mapping ``{value, unit, source}`` whose unit is the
    option's.
    """
    path = Path(path)
    doc = checked_mapping(read_yaml(path, 'profile'), str(path),
                          ('name', 'description', 'seed', 'options'))
    for key in ('name', 'description'):
        if not isinstance(doc[key], str) or not doc[key].strip():
            raise ConfigError(f'{path}: {key}: must be a non-empty string')
    fields = option_fields()
    options = checked_mapping(doc['options'], f'{path}: options', tuple(f.name for f in fields))
    values, sources = {}, []
    for field in fields:
        where = f'{path}: options.{field.name}'
        entry = checked_mapping(options[field.name], where, ('value', 'unit', 'source'))
        if entry['unit'] != field.metadata['unit']:
            raise ConfigError(
                f"{where}.unit: {entry['unit']!r} must be {field.metadata['unit']!r}")
        if not isinstance(entry['source'], str) or not entry['source'].strip():
            raise ConfigError(f'{where}.source: must say where the value comes from')
        values[field.name] = entry['value']
        sources.append((field.name, entry['source']))
    try:
        return RobotProfile(**values, seed=doc['seed'], name=doc['name'], sources=tuple(sources))
    except ConfigError as exc:
        raise ConfigError(f'{path}: {exc}') from exc
