"""
Property-based tests (hypothesis) of the core's validation of message contents, for every model.

Whatever a message can hold (nan, ±inf, ±1e308, any int32/uint32 stamp, wrong sizes, unknown or
repeated names, garbage labels), the core either accepts it with finite results or raises a
BalanceError (which the nodes report on /diagnostics): never another exception, never a
non-finite or out-of-limits command.  Seeds are derandomized, so CI runs the same examples.
"""
from __future__ import annotations

from functools import cache
import math

from balance_ros.core.control.gain_table import load_table
from balance_ros.core.control.safety import (
    ControllerSettings, match_gains, SafeController, startup_schedule,
)
from balance_ros.core.control.scheduling import GainScheduler, SchedulerSettings
from balance_ros.core.dynamics.simulation import Simulation, SimulatorSettings
from balance_ros.core.errors import BalanceError, ConfigError
from balance_ros.core.estimation.observer import EstimatorSettings, PushEstimator
from balance_ros.core.io.interfaces import (
    check_time, ESTIMATE_FIELDS, ESTIMATE_LABEL, gain_labels, parse_stamp_label, PushEstimate,
    PushWrench, STAMP_LABEL, stamp_label, stamp_seconds, TIME_RANGE,
)
from balance_ros.core.model.push import PushKind
from balance_ros.core.parameters import node_settings
from factory import CASES, REPO, robot
from hypothesis import given, HealthCheck, settings
from hypothesis import strategies as st
import numpy as np
import pytest

FUZZ = settings(derandomize=True, deadline=None, max_examples=150,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
MODELS = [case.name for case in CASES]
TABLED = [case.name for case in CASES if case.has_tables]
"""The models whose gain tables exist (the controller starts on one, the scheduler needs both)."""
EXTREMES = (math.nan, math.inf, -math.inf, 1e308, -1e308, 1.7976931348623157e308, 5e-324, 0.0,
            -0.0)

wild = st.one_of(st.sampled_from(EXTREMES), st.floats(allow_nan=True, allow_infinity=True),
                 st.floats(-10.0, 10.0))
"""Any double a message can carry, extremes often."""
finite = st.one_of(st.sampled_from((1e308, -1e308, 5e-324, 0.0)),
                   st.floats(allow_nan=False, allow_infinity=False), st.floats(-10.0, 10.0))
message_stamps = st.tuples(st.integers(-2**31, 2**31 - 1), st.integers(0, 2**32 - 1))
"""Any builtin_interfaces/Time: int32 sec, uint32 nanosec (≥ 10⁹ included)."""


def vectors(size: int | None = None, values: st.SearchStrategy = wild) -> st.SearchStrategy:
    """Return lists of ``size`` values (any size 0..9 when None)."""
    return st.lists(values, min_size=size or 0, max_size=size if size is not None else 9)


def model_file(name: str) -> str:
    return f'config/models/{name}.yaml'


@cache
def simulation(name: str) -> Simulation:
    r = robot(name)
    return Simulation(r, node_settings(SimulatorSettings, 'simulator', r, model_file(name)))


@cache
def controller_parts(name: str) -> tuple[ControllerSettings, object]:
    r = robot(name)
    s = node_settings(ControllerSettings, 'torque_controller', r, model_file(name))
    return s, startup_schedule(load_table(REPO / s.startup_table, r), r)


@cache
def scheduler(name: str) -> GainScheduler:
    r = robot(name)
    s = node_settings(SchedulerSettings, 'gain_scheduler', r, model_file(name))
    return GainScheduler(r, s, load_table(REPO / s.impulse_table, r),
                         load_table(REPO / s.constant_table, r))


def estimator(name: str) -> PushEstimator:
    r = robot(name)
    return PushEstimator(r, node_settings(EstimatorSettings, 'push_estimator', r,
                                          model_file(name)))


def names_of(name: str) -> st.SearchStrategy:
    """Joint name lists: the model's in any order, some missing, unknown or repeated."""
    joints = robot(name).joint_names
    return st.one_of(
        st.permutations(joints).map(list),
        st.lists(st.sampled_from((*joints, 'knee', '', 'ankle ')), max_size=len(joints) + 2))


# --- stamps and labels ------------------------------------------------------------------------


@FUZZ
@given(message_stamps)
def test_every_message_stamp_is_a_finite_number_and_times_are_checked(
        stamp: tuple[int, int]) -> None:
    seconds = stamp_seconds(*stamp)
    assert math.isfinite(seconds)
    if TIME_RANGE[0] <= seconds < TIME_RANGE[1]:
        assert check_time(seconds, 'stamp') == seconds
    else:
        with pytest.raises(ConfigError, match='is not a time'):
            check_time(seconds, 'stamp')


@FUZZ
@given(st.one_of(st.text(), st.text().map(lambda t: STAMP_LABEL + t),
                 st.integers(0, 10**25).map(lambda n: f'{STAMP_LABEL}{n}')))
def test_stamp_labels_parse_or_are_rejected(label: str) -> None:
    try:
        seconds = parse_stamp_label(label)
    except ConfigError:
        return
    assert math.isfinite(seconds) and seconds >= 0
    assert parse_stamp_label(stamp_label(round(seconds * 1e9))) == pytest.approx(
        seconds, abs=1e-6 * max(1, seconds))


def test_stamp_labels_that_crashed() -> None:
    """A unicode digit (isdigit, but not int) and a 400-digit number (no float) are no stamps."""
    for label in (f'{STAMP_LABEL}²', f'{STAMP_LABEL}{"9" * 400}', f'{STAMP_LABEL}٣'):
        with pytest.raises(ConfigError, match='is not stamp_ns='):
            parse_stamp_label(label)


labels = st.one_of(
    st.just(ESTIMATE_LABEL),
    st.permutations(ESTIMATE_FIELDS).map(lambda f: 'push=' + ','.join(f)),
    st.lists(st.sampled_from((*ESTIMATE_FIELDS, 'mass')),
             max_size=10).map(lambda f: 'push=' + ','.join(f)), st.text(max_size=20))


@FUZZ
@given(labels, vectors(values=wild))
def test_push_estimates_decode_finite_or_are_rejected(label: str, values: list[float]) -> None:
    try:
        estimate = PushEstimate.from_array(label, values)
    except ConfigError:
        return
    names = label[len('push='):].split(',')
    assert len(set(names)) == len(names) and len(values) == len(names)
    assert all(math.isfinite(v) for v in estimate.to_array())


def test_a_repeated_estimate_field_is_rejected() -> None:
    label = 'push=' + ','.join((*ESTIMATE_FIELDS[:-1], 'kind'))
    with pytest.raises(ConfigError, match='once'):
        PushEstimate.from_array(label, [0.0] * len(ESTIMATE_FIELDS))


# --- pushes -----------------------------------------------------------------------------------


@FUZZ
@given(vectors(3), vectors(3))
def test_push_wrenches_decode_finite_or_are_rejected(force: list[float],
                                                     moment: list[float]) -> None:
    try:
        push = PushWrench.from_wrench(np.array(force), np.array(moment))
    except ConfigError:
        return
    assert all(math.isfinite(x) for x in (push.force, push.height, push.direction))
    assert push.force >= 0 and -math.pi <= push.direction <= math.pi


def test_the_push_that_overflowed() -> None:
    """/push/request of 1e308 N killed the simulator (OverflowError squaring its size)."""
    push = PushWrench.from_wrench(np.array([1e308, 0.0, 0.0]), np.array([0.0, 1e308, 0.0]))
    assert (push.force, push.height, push.direction) == (1e308, 1.0, 0.0)
    with pytest.raises(ConfigError, match='too large'):
        PushWrench.from_wrench(np.array([1.7e308, 1.7e308, 0.0]), np.zeros(3))


@pytest.mark.parametrize('name', MODELS)
@FUZZ
@given(stamp=message_stamps, force=vectors(), moment=vectors())
def test_push_requests_are_accepted_or_rejected_never_raise(name: str, stamp: tuple[int, int],
                                                            force: list[float],
                                                            moment: list[float]) -> None:
    outcome = simulation(name).request(stamp_seconds(*stamp), force, moment)
    assert outcome.accepted or outcome.problem


@pytest.mark.parametrize('name', MODELS)
@FUZZ
@given(vectors())
def test_commands_are_clipped_or_rejected(name: str, command: list[float]) -> None:
    sim, limit = simulation(name), robot(name).effort_limit
    try:
        torque = sim.clip_command(sim.order.to_model(command))
    except ConfigError:
        return
    assert np.all(np.isfinite(torque)) and np.all(np.abs(torque) <= limit)


# --- the controller's safety layer -----------------------------------------------------------


def controller_inputs(name: str) -> st.SearchStrategy:
    """
    One input of the controller.

    A joint state, gains, a desired state, a foot wrench or a tick.
    """
    r = robot(name)
    n, m = r.nu, 2 * r.nu
    stamps = st.one_of(message_stamps.map(lambda s: stamp_seconds(*s)),
                       st.integers(0, 400).map(lambda k: k * 0.01))
    values = st.one_of(vectors(n), vectors())
    labels = st.one_of(
        st.just(list(gain_labels(r.joint_names, r.state_names))),
        st.just([*gain_labels(r.joint_names, r.state_names),
                 stamp_label(0)]),
        st.lists(
            st.one_of(st.text(max_size=12),
                      st.sampled_from(gain_labels(r.joint_names, r.state_names))), max_size=4))
    gains = st.tuples(st.just('gains'), labels, st.lists(st.integers(0, 2**32 - 1), max_size=4),
                      st.one_of(vectors(n * m), vectors()),
                      st.one_of(st.just(0), st.integers(0, 2**32 - 1)))
    state = st.tuples(st.just('state'), stamps, names_of(name), values, values)
    desired = st.tuples(st.just('desired'), stamps, names_of(name), values, values,
                        st.one_of(st.just([]), values))
    wrench = st.tuples(st.just('wrench'), st.sampled_from([c.name for c in r.contacts]), stamps,
                       vectors(6))
    tick = st.tuples(st.just('tick'), st.floats(0.0, 10.0))
    return st.one_of(state, gains, desired, wrench, tick)


def feed(controller: SafeController, op: tuple, wall: float) -> object:
    kind, *args = op
    if kind == 'state':
        return controller.on_joint_state(*args, now=wall)
    if kind == 'gains':
        labels, sizes, data, offset = args
        return controller.on_gains(labels, sizes[:len(labels)] + [1] * (len(labels) - len(sizes)),
                                   data, offset)
    if kind == 'desired':
        return controller.on_desired(*args)
    if kind == 'wrench':
        return controller.on_foot_wrench(*args)
    return controller.tick(wall + args[0])


@pytest.mark.parametrize('name', TABLED)
@FUZZ
@given(data=st.data())
def test_every_command_is_finite_and_within_the_effort_limits(name: str,
                                                              data: st.DataObject) -> None:
    settings_, startup = controller_parts(name)
    controller = SafeController(settings_, robot(name), startup)
    limit = robot(name).effort_limit
    for wall, op in enumerate(data.draw(st.lists(controller_inputs(name), min_size=1,
                                                 max_size=30))):
        output = feed(controller, op, float(wall))
        if output.command is not None:
            assert np.all(np.isfinite(output.command)), (op, output)
            assert np.all(np.abs(output.command) <= limit), (op, output)


@pytest.mark.parametrize('name', MODELS)
@FUZZ
@given(labels=st.lists(st.text(max_size=30),
                       max_size=4), sizes=st.lists(st.integers(0, 2**32 - 1), max_size=4),
       data=vectors(), offset=st.integers(0, 2**32 - 1))
def test_gains_layouts_decode_finite_or_are_rejected(name: str, labels: list[str],
                                                     sizes: list[int], data: list[float],
                                                     offset: int) -> None:
    r = robot(name)
    try:
        gains, stamp = match_gains(labels, sizes, data, offset, r.joint_names, r.state_names)
    except ConfigError:
        return
    assert gains.shape == (r.nu, 2 * r.nu) and np.all(np.isfinite(gains))
    assert stamp is None or math.isfinite(stamp)


# --- the estimator and the scheduler ---------------------------------------------------------


def estimator_samples(name: str) -> st.SearchStrategy:
    r = robot(name)
    n, feet = r.nu, len(r.contacts)
    stamps = st.one_of(message_stamps.map(lambda s: stamp_seconds(*s)),
                       st.integers(0, 40).map(lambda k: k * 0.01))
    return st.tuples(stamps, st.one_of(vectors(n, finite), vectors()),
                     st.one_of(vectors(n, finite), vectors()),
                     st.one_of(vectors(n, finite), vectors()),
                     st.one_of(vectors(6 * feet, finite), vectors()))


@pytest.mark.parametrize('name', MODELS)
@FUZZ
@given(data=st.data())
def test_estimates_are_finite_or_the_sample_is_rejected(name: str, data: st.DataObject) -> None:
    push_estimator = estimator(name)
    for stamp, q, v, effort, wrenches in data.draw(
            st.lists(estimator_samples(name), min_size=1, max_size=12)):
        try:
            estimate = push_estimator.update(stamp, q, v, effort, wrenches)
        # the node reports it ('rejected input'); a lateral knee at 1e308 m has no foot placement
        except BalanceError:
            continue
        assert all(math.isfinite(x) for x in estimate.to_array()), estimate


@pytest.mark.parametrize('name', MODELS)
@pytest.mark.parametrize('field', ['q', 'v', 'effort', 'wrench'])
def test_a_huge_sample_does_not_poison_the_estimator(name: str, field: str) -> None:
    """
    A joint state with velocities or efforts of 1e308 used to turn the observers' state to nan.

    For good (the estimate then read 'no push' forever); now it is rejected (beyond MAX_MAGNITUDE)
    and the observers go on as if it never came.
    """
    r = robot(name)
    rest = {
        'q': np.zeros(r.nu), 'v': np.zeros(r.nu), 'effort': np.zeros(r.nu), 'wrench':
        np.tile([0.0, 0.0, r.weight / len(r.contacts), 0.0, 0.0, 0.0], len(r.contacts))
    }
    clean, dirty = estimator(name), estimator(name)
    for k in range(4):
        assert (clean.update(0.01 * k, rest['q'], rest['v'], rest['effort'], rest['wrench'])
                == dirty.update(0.01 * k, rest['q'], rest['v'], rest['effort'], rest['wrench']))
    huge = {**rest, field: np.full_like(rest[field], 1e308)}
    with pytest.raises(ConfigError, match='overflow'):
        dirty.update(0.035, huge['q'], huge['v'], huge['effort'], huge['wrench'])
    pushed = {**rest, 'effort': np.full(r.nu, 30.0)}
    for k in range(4, 8):
        expected = clean.update(0.01 * k, pushed['q'], pushed['v'], pushed['effort'],
                                pushed['wrench'])
        assert dirty.update(0.01 * k, pushed['q'], pushed['v'], pushed['effort'],
                            pushed['wrench']) == expected
        assert all(math.isfinite(x) for x in expected.to_array())


@pytest.mark.parametrize('name', TABLED)
@FUZZ
@given(stamp=finite, kind=st.sampled_from([None, *PushKind]), values=vectors(6, finite))
def test_schedules_are_finite_for_any_finite_estimate(name: str, stamp: float,
                                                      kind: PushKind | None,
                                                      values: list[float]) -> None:
    gain_scheduler = scheduler(name)
    try:
        schedule = gain_scheduler.schedule(PushEstimate(stamp, kind, *values))
    except BalanceError:
        assert not 0 <= stamp < 2**31
        return
    assert all(np.all(np.isfinite(a)) for a in gain_scheduler.in_command_order(schedule))
