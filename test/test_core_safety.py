"""
core.safety: settings and input validation, name mapping, lockstep pairing, stale fallback.

Torque guard.
"""
import dataclasses
import math
from pathlib import Path

from balance_ros.core.control.gain_table import GainTable, load_table
from balance_ros.core.control.law import (
    control_torque, foot_bounds, FootClip, LOAD_TOLERANCE, Schedule)
from balance_ros.core.control.lqr_tables import upright_lqr_tables
from balance_ros.core.control.safety import (
    Cleared, ControllerSettings, DESIRED_REJECTED, FOOT_STALE, GAINS_REJECTED, guard_torque,
    JOINT_REJECTED, match_gains, match_joint_state, OUT_OF_ORDER, Output, Problem, SafeController,
    SCHEDULE_LATE, SCHEDULE_LOST, SCHEDULE_STALE, STALE, startup_schedule, TORQUE_NOT_FINITE,
    WRENCH_LATE, WRENCH_REJECTED,
)
from balance_ros.core.errors import ConfigError, TableError
from balance_ros.core.io.interfaces import gain_labels, stamp_label, stamp_seconds
from balance_ros.core.model.contact_robot import ContactRobot
from balance_ros.core.model.push import PushKind
from balance_ros.core.optimization.statics import Statics
from factory import robot
from hypothesis import given, settings as hsettings, strategies as st
import numpy as np
import pytest

JOINTS = ('ankle', 'hip')
STATES = ('ankle.position', 'hip.position', 'ankle.velocity', 'hip.velocity')
K = np.array([[300.0, -50.0, 40.0, 5.0], [20.0, 150.0, 10.0, 30.0]])
PERIOD = 0.01


@pytest.fixture(scope='module')
def sagittal() -> ContactRobot:
    """Return the sagittal model file's robot."""
    return robot('sagittal')


@pytest.fixture(scope='module')
def table(repo_root: Path, sagittal: ContactRobot) -> GainTable:
    """Return the shipped impulse table, the controller's default startup table."""
    return load_table(repo_root / 'gain_tables' / 'sagittal_impulse.json', sagittal)


def make(model: ContactRobot, table: GainTable, **overrides: object) -> SafeController:
    """Return a controller with default settings except ``overrides``."""
    return SafeController(ControllerSettings(**overrides), model, startup_schedule(table, model))


def bounds(model: ContactRobot, load: float) -> np.ndarray:
    """
    Return the expected clip at a foot load (normal force over body weight).

    With the default margin.
    """
    return foot_bounds(model.effort_limit, model.foot_levers(), np.array([load * model.weight]),
                       0.95)


def keys(output: Output, kind: type) -> set[str]:
    """Keys of the output's events of one kind (Problem or Cleared)."""
    return {e.key for e in output.events if isinstance(e, kind)}


def publish_gains(controller: SafeController, gains: np.ndarray, efforts: tuple[str, ...] = JOINTS,
                  states: tuple[str, ...] = STATES) -> Output:
    """Feed a gains message whose rows and columns are named ``efforts`` and ``states``."""
    return controller.on_gains(list(gain_labels(efforts, states)), [len(efforts), len(states)],
                               list(np.ravel(gains)), 0)


def feed(controller: SafeController, stamp: float, q: tuple[float, float],
         v: tuple[float, float] = (0.0, 0.0), now: float = 0.0, wrench_z: float | None = None,
         model: ContactRobot | None = None) -> Output:
    """
    Return a joint state in model order.

    (after a foot wrench of the same stamp when ``wrench_z`` is given).
    """
    if wrench_z is not None:
        controller.on_foot_wrench('foot', stamp, (0.0, 0.0, wrench_z, 0.0, 0.0, 0.0))
    return controller.on_joint_state(stamp, list(JOINTS), list(q), list(v), now)


# --- settings ------------------------------------------------------------------------------------


@pytest.mark.parametrize('name, value', [('stale_periods', 0), ('stale_periods', 2.5),
                                         ('stale_periods', True), ('schedule_timeout', 0.0),
                                         ('schedule_timeout', math.inf), ('cop_margin', 0.0),
                                         ('cop_margin', 1.5), ('foot_load_timeout', -1),
                                         ('stale_foot_load', -0.1), ('stale_foot_load', math.nan),
                                         ('fallback', 'hold'), ('damping', -1.0),
                                         ('damping', math.nan), ('damping_periods', 4),
                                         ('startup_table', ''), ('joints', ('ankle', 'ankle')),
                                         ('control_period', 0.0), ('mode', 'fast'),
                                         ('schedule_age_periods', 0), ])
def test_settings_reject_bad_values_by_name(name: str, value: object) -> None:
    """Each bad parameter value raises ConfigError naming that parameter."""
    with pytest.raises(ConfigError, match=f"'{name}'"):
        ControllerSettings(**{name: value})


def test_settings_defaults_are_documented() -> None:
    """Every field has a doc string (the parameter description) and the defaults validate."""
    ControllerSettings()
    assert all(f.metadata.get('doc') for f in dataclasses.fields(ControllerSettings))


def test_joints_parameter_must_name_the_model_joints(sagittal: ContactRobot,
                                                     table: GainTable) -> None:
    """A joints parameter that is not a permutation of the model's joints stops the controller."""
    with pytest.raises(ConfigError, match="parameter 'joints'.*unknown.*knee"):
        make(sagittal, table, joints=('ankle', 'knee'))
    with pytest.raises(ConfigError, match="parameter 'joints'.*missing.*hip"):
        make(sagittal, table, joints=('ankle',))


# --- name matching -------------------------------------------------------------------------------


def test_match_joint_state_maps_shuffled_names() -> None:
    """Names in any order come back in the expected order."""
    q, v = match_joint_state(['c', 'a', 'b'], [3.0, 1.0, 2.0], [30.0, 10.0, 20.0], ('a', 'b', 'c'))
    np.testing.assert_array_equal(q, [1.0, 2.0, 3.0])
    np.testing.assert_array_equal(v, [10.0, 20.0, 30.0])


@pytest.mark.parametrize('names, positions, velocities, reason', [
    (['ankle', 'knee'], [0.0, 0.0], [0.0, 0.0], 'unknown names'),
    (['ankle'], [0.0], [0.0], 'missing names'),
    (['ankle', 'hip', 'hip'], [0.0] * 3, [0.0] * 3, 'duplicate names'),
    (['ankle', 'hip'], [0.0], [0.0, 0.0], '2 names but 1 positions'),
    (['ankle', 'hip'], [0.0, 0.0], [], '2 names but 0 velocities'),
    (['ankle', 'hip'], [math.nan, 0.0], [0.0, 0.0], 'non-finite'),
    (['ankle', 'hip'], [0.0, 0.0], [0.0, -math.inf], 'non-finite'),
])
def test_match_joint_state_errors(names: list[str], positions: list[float],
                                  velocities: list[float], reason: str) -> None:
    """Each malformed joint state raises ConfigError with its reason."""
    with pytest.raises(ConfigError, match=reason):
        match_joint_state(names, positions, velocities, JOINTS)


def test_match_gains_maps_rows_and_columns_by_name() -> None:
    """Shuffled effort and state labels give K in model order."""
    efforts = ('hip', 'ankle')
    states = ('hip.velocity', 'ankle.position', 'ankle.velocity', 'hip.position')
    shuffled = K[np.ix_([1, 0], [3, 0, 2, 1])]
    got, stamp = match_gains(list(gain_labels(efforts, states)), [2, 4], list(shuffled.ravel()), 0,
                             JOINTS, STATES)
    np.testing.assert_array_equal(got, K)
    assert stamp is None


def test_match_gains_honours_the_data_offset() -> None:
    """Values before data_offset are padding."""
    got, _ = match_gains(list(gain_labels(JOINTS, STATES)), [2, 4], [99.0, 98.0, *K.ravel()], 2,
                         JOINTS, STATES)
    np.testing.assert_array_equal(got, K)


def test_match_gains_reads_the_schedule_stamp() -> None:
    """A third dimension of size 1 labelled stamp_ns=<int> carries the schedule's stamp."""
    labels = [*gain_labels(JOINTS, STATES), stamp_label(1_790_000_000)]
    got, stamp = match_gains(labels, [2, 4, 1], list(K.ravel()), 0, JOINTS, STATES)
    np.testing.assert_array_equal(got, K)
    assert stamp == stamp_seconds(1, 790_000_000)


@pytest.mark.parametrize('labels, sizes, data, reason', [
    (['efforts=ankle,hip'], [2], list(K.ravel()), '1 layout dimensions'),
    ([*gain_labels(JOINTS, STATES), 'stamp_ns=12'], [2, 4, 2], list(
        K.ravel()), 'stamp dimension has size 2'),
    ([*gain_labels(JOINTS, STATES), 'stamp_ns=-1'], [2, 4, 1], list(
        K.ravel()), 'is not stamp_ns='),
    ([*gain_labels(JOINTS, STATES), 'when=12'], [2, 4, 1], list(K.ravel()), 'is not stamp_ns='),
    (['rows=ankle,hip', gain_labels(JOINTS, STATES)[1]], [2, 4], list(
        K.ravel()), "does not start with 'efforts='"),
    (list(gain_labels(JOINTS, STATES)), [2, 3], list(K.ravel()), 'dimension sizes'),
    (list(gain_labels(JOINTS, STATES)), [2, 4], list(K.ravel())[:7], '7 values'),
    (list(gain_labels(('ankle', 'knee'), STATES)), [2, 4], list(K.ravel()), 'unknown names'),
    (list(gain_labels(JOINTS, STATES[:3] +
                      ('hip.effort', ))), [2, 4], list(K.ravel()), 'unknown names'),
    (list(gain_labels(('ankle', 'ankle'), STATES)), [2, 4], list(K.ravel()), 'duplicate names'),
    (list(gain_labels(('ankle', ), STATES)), [1, 4], list(K.ravel())[:4], 'missing names'),
    (list(gain_labels(JOINTS, STATES)), [2, 4], [math.nan] + list(K.ravel())[1:], 'non-finite'),
    (list(gain_labels(JOINTS, STATES)), [2, 4], [math.inf] + list(K.ravel())[1:], 'non-finite'),
])
def test_match_gains_errors(labels: list[str], sizes: list[int], data: list[float],
                            reason: str) -> None:
    """Each malformed gains message raises ConfigError with its reason."""
    with pytest.raises(ConfigError, match=reason):
        match_gains(labels, sizes, data, 0, JOINTS, STATES)


# --- torque guard and startup --------------------------------------------------------------------


def test_guard_torque_clips_and_zeroes_non_finite() -> None:
    """Finite torques are clipped to ±limit; any non-finite entry gives zeros and False."""
    limit = np.array([50.0, 157.0])
    tau, ok = guard_torque(np.array([80.0, -200.0]), limit)
    assert ok and tau.tolist() == [50.0, -157.0]
    tau, ok = guard_torque(np.array([1.0, math.nan]), limit)
    assert not ok and tau.tolist() == [0.0, 0.0]


def test_startup_schedule_is_the_no_push_entry(sagittal: ContactRobot, table: GainTable) -> None:
    """
    Startup gains, desired state and desired efforts are the table's size-0 lookup.

    At the head.
    """
    expected = table.lookup(0.0, sagittal.head_height(), 0.0)
    schedule = startup_schedule(table, sagittal)
    np.testing.assert_array_equal(schedule.gains, expected.gains)
    np.testing.assert_array_equal(schedule.desired, expected.desired)
    np.testing.assert_array_equal(schedule.efforts, expected.u_desired)


def test_startup_schedule_rejects_another_state_order(sagittal: ContactRobot,
                                                      table: GainTable) -> None:
    """A table whose state order differs from the model's is refused."""
    swapped = dataclasses.replace(
        table, states=('hip.position', 'ankle.position', 'ankle.velocity', 'hip.velocity'))
    with pytest.raises(TableError, match='state order'):
        startup_schedule(swapped, sagittal)


def test_foot_clip_bounds_a_command_by_the_load_it_leaves() -> None:
    """
    With a load response, a foot's joint is clipped on the lower of its measured load and the one.

    The command leaves, never on a higher one; without a response, or a previous command, on the
    measured load.
    """
    limit, levers = np.array([100.0, 100.0]), np.array([[0.1, 0.0]])  # effort 0 tips the foot
    schedule = Schedule(np.eye(2), np.zeros(2), np.zeros(2))  # u = -x
    state, normals, previous = np.array([-30.0, -50.0]), np.array([200.0]), np.zeros(2)
    unloading = np.array([[0.0, -0.5]])  # each N m of effort 1 unloads the foot by 0.5 N
    measured = [0.95 * 0.1 * 200.0, 50.0]
    assert FootClip(limit, levers, 0.95).command(schedule, state, normals,
                                                 previous) == pytest.approx(measured)
    # effort 1 at 50 leaves 175 N: the foot's joint gets 0.95 x 0.1 x 175
    assert FootClip(limit, levers, 0.95, unloading).command(
        schedule, state, normals, previous) == pytest.approx([0.95 * 0.1 * 175.0, 50.0])
    assert FootClip(limit, levers, 0.95, -unloading).command(
        schedule, state, normals, previous) == pytest.approx(measured)
    assert FootClip(limit, levers, 0.95, unloading).command(
        schedule, state, normals, None) == pytest.approx(measured)


def test_foot_clip_settles_on_the_load_its_own_clipped_joint_leaves() -> None:
    """
    A foot whose clipped joint moves its own load is clipped on the load the final command leaves.

    The fixed point of load and clip, not the first few passes towards it.
    """
    limit, levers = np.array([100.0, 100.0]), np.array([[0.1, 0.0]])
    schedule = Schedule(np.eye(2), np.zeros(2), np.zeros(2))  # u = -x
    state, normals, previous = np.array([-30.0, -50.0]), np.array([200.0]), np.zeros(2)
    # the foot's own joint unloads it by 2 N, the other by 0.5 N, per N m
    response = np.array([[-2.0, -0.5]])
    command = FootClip(limit, levers, 0.95, response).command(schedule, state, normals, previous)
    # load = 200 - 0.5 x 50 - 2 x (0.95 x 0.1 x load)
    load = 175.0 / (1.0 + 2.0 * 0.95 * 0.1)
    assert command == pytest.approx([0.95 * 0.1 * load, 50.0], abs=1e-3)
    assert normals + response @ command == pytest.approx([load], abs=LOAD_TOLERANCE)


# --- the controller ------------------------------------------------------------------------------


def test_first_command_uses_the_startup_schedule_and_stale_foot_load(sagittal: ContactRobot,
                                                                     table: GainTable) -> None:
    """
    Without scheduler or foot wrench the startup schedule is used with the foot clip.

    At load 0.5.
    """
    controller = make(sagittal, table)
    x = np.array([0.05, -0.02, 0.1, 0.0])
    out = feed(controller, 1.0, (0.05, -0.02), (0.1, 0.0))
    start = startup_schedule(table, sagittal)
    np.testing.assert_allclose(
        out.command, control_torque(start.gains, x, start.desired, bounds(sagittal, 0.5)))
    assert abs(out.command[0]) == pytest.approx(50 * 0.5 *
                                                0.95)  # saturated at the reduced ankle clip
    assert FOOT_STALE in keys(out, Problem)


def test_command_order_follows_the_joints_parameter(sagittal: ContactRobot,
                                                    table: GainTable) -> None:
    """Commands list the torques in the joints parameter's order."""
    x = (0.01, -0.02)
    normal = feed(make(sagittal, table), 1.0, x).command
    reversed_ = feed(make(sagittal, table, joints=('hip', 'ankle')), 1.0, x).command
    np.testing.assert_array_equal(reversed_, normal[::-1])


def test_gains_desired_and_load_are_used(sagittal: ContactRobot, table: GainTable) -> None:
    """
    A known K, x_d and foot load give control_torque's value.

    The joint state may list names in any order.
    """
    controller = make(sagittal, table)
    assert keys(
        publish_gains(controller, K[np.ix_([1, 0], [1, 0, 3, 2])], ('hip', 'ankle'),
                      ('hip.position', 'ankle.position', 'hip.velocity', 'ankle.velocity')),
        Cleared) == {GAINS_REJECTED}
    controller.on_desired(5.0, ['hip', 'ankle'], [-0.01, 0.02], [0.0, 0.1])
    load = 0.8
    controller.on_foot_wrench('foot', 1.0, (3.0, 1.0, load * sagittal.weight, 0.5, 0.1, 0.0))
    out = controller.on_joint_state(1.0, ['hip', 'ankle'], [0.03, 0.05], [0.2, -0.1], 0.0)
    x, x_d = np.array([0.05, 0.03, -0.1, 0.2]), np.array([0.02, -0.01, 0.1, 0.0])
    np.testing.assert_allclose(out.command, control_torque(K, x, x_d, bounds(sagittal, load)))
    assert FOOT_STALE in keys(out, Cleared) and not keys(out, Problem)


def test_rejected_gains_and_desired_keep_the_last_valid(sagittal: ContactRobot,
                                                        table: GainTable) -> None:
    """Gains of NaN, unknown labels and a desired state of NaN are reported and change nothing."""
    controller = make(sagittal, table)
    publish_gains(controller, K)
    controller.on_desired(5.0, list(JOINTS), [0.01, 0.0], [0.0, 0.0])
    before = controller.schedule
    bad_gains = [publish_gains(controller, np.full((2, 4), math.nan)),
                 publish_gains(controller, K, ('ankle', 'knee'))]
    assert all(keys(o, Problem) == {GAINS_REJECTED} for o in bad_gains)
    bad_desired = controller.on_desired(6.0, list(JOINTS), [math.nan, 0.0], [0.0, 0.0])
    assert keys(bad_desired, Problem) == {DESIRED_REJECTED}
    np.testing.assert_array_equal(controller.schedule.gains, before.gains)
    np.testing.assert_array_equal(controller.schedule.desired, before.desired)


def test_rejected_joint_state_gets_no_command(sagittal: ContactRobot, table: GainTable) -> None:
    """
    A NaN, unknown-name or short joint state is reported and not commanded.

    The next valid one clears it.
    """
    controller = make(sagittal, table)
    for names, q in ((['ankle', 'hip'], [math.nan, 0.0]), (['ankle',
                                                            'knee'], [0.0,
                                                                      0.0]), (['ankle'], [0.0])):
        out = controller.on_joint_state(1.0, names, q, [0.0] * len(q), 0.0)
        assert out.command is None and keys(out, Problem) == {JOINT_REJECTED}
    out = feed(controller, 1.0, (0.0, 0.0))
    assert out.command is not None and JOINT_REJECTED in keys(out, Cleared)


def test_out_of_order_and_duplicate_stamps_are_dropped(sagittal: ContactRobot,
                                                       table: GainTable) -> None:
    """
    Stamps at or before the last used are dropped and reported.

    A newer one clears the episode.
    """
    controller = make(sagittal, table)
    assert feed(controller, 2.0, (0.0, 0.0)).command is not None
    for stamp in (1.0, 2.0):
        out = feed(controller, stamp, (0.0, 0.0))
        assert out.command is None and keys(out, Problem) == {OUT_OF_ORDER}
    out = feed(controller, 2.01, (0.0, 0.0))
    assert out.command is not None and OUT_OF_ORDER in keys(out, Cleared)


def test_foot_load_staleness_and_rejection(sagittal: ContactRobot, table: GainTable) -> None:
    """
    An old foot wrench clips at min(0.5, last load).

    A non-finite one is ignored and reported (realtime: a joint state never waits for a wrench).
    """
    controller = make(sagittal, table, mode='realtime')
    publish_gains(controller, np.array([[1000.0, 0, 0, 0], [0, 0, 0,
                                                            0]]))  # ankle saturates at any clip
    weight = sagittal.weight
    assert feed(controller, 1.0, (0.5, 0.0), wrench_z=weight).command[0] == pytest.approx(-47.5)
    out = feed(controller, 1.0 + 6 * PERIOD, (0.5, 0.0))  # 6 periods after the wrench: stale
    assert out.command[0] == pytest.approx(-50 * 0.5 * 0.95) and FOOT_STALE in keys(out, Problem)
    assert feed(controller, 1.1, (0.5, 0.0),
                wrench_z=0.2 * weight).command[0] == pytest.approx(-50 * 0.2 * 0.95)
    rejected = controller.on_foot_wrench('foot', 1.2, (0.0, 0.0, math.nan, 0.0, 0.0, 0.0))
    assert keys(rejected, Problem) == {WRENCH_REJECTED}
    out = feed(controller, 1.2,
               (0.5, 0.0))  # the 0.2 load of 1.1 is 10 periods old: stale, min(0.5, 0.2)
    assert out.command[0] == pytest.approx(-50 * 0.2 * 0.95) and FOOT_STALE in keys(out, Problem)
    assert WRENCH_REJECTED in keys(
        controller.on_foot_wrench('foot', 1.3, (0.0, 0.0, weight, 0, 0, 0)), Cleared)


def test_lockstep_waits_for_each_foot_wrench_of_the_joint_state(sagittal: ContactRobot,
                                                                table: GainTable) -> None:
    """
    Lockstep: a joint state is commanded with the foot wrenches of its own stamp.

    It waits for a late one (commanded when it arrives), at most schedule_timeout (then with the
    last one, "foot wrench late"); a foot never heard from is not waited for.
    """
    saturating = np.array([[1000.0, 0, 0, 0], [0, 0, 0, 0]])  # the ankle torque is the clip
    unheard = make(sagittal, table)
    publish_gains(unheard, saturating)
    assert unheard.on_joint_state(1.0, list(JOINTS), [0.5, 0.0], [0.0, 0.0], 10.0).command[0] == (
        pytest.approx(-50 * 0.5 * 0.95))
    controller = make(sagittal, table)
    publish_gains(controller, saturating)
    weight = sagittal.weight
    assert feed(controller, 1.0, (0.5, 0.0), wrench_z=weight, now=10.0).command[0] == (
        pytest.approx(-47.5))
    assert feed(controller, 1.01, (0.5, 0.0), now=10.01).command is None
    assert controller.tick(10.02).command is None
    out = controller.on_foot_wrench('foot', 1.01, (0.0, 0.0, 0.2 * weight, 0.0, 0.0, 0.0))
    assert out.command[0] == pytest.approx(-50 * 0.2 * 0.95)
    assert WRENCH_LATE in keys(out, Cleared) and WRENCH_LATE not in keys(out, Problem)
    assert feed(controller, 1.02, (0.5, 0.0), now=10.02).command is None
    assert controller.tick(10.069).command is None
    late = controller.tick(10.07)
    assert late.command[0] == pytest.approx(-50 * 0.2 * 0.95)  # the wrench of 1.01
    assert keys(late, Problem) == {WRENCH_LATE}
    assert controller.on_foot_wrench('foot', 1.02, (0, 0, weight, 0, 0, 0)).command is None


def _desired(controller: SafeController, stamp: float, hip: float) -> Output:
    """Return a desired state stamped ``stamp`` whose hip position is ``hip`` (the rest zero)."""
    return controller.on_desired(stamp, list(JOINTS), [0.0, hip], [0.0, 0.0])


def _with(table: GainTable, model: ContactRobot, state: tuple[float, float],
          hip: float) -> np.ndarray:
    """
    Return the startup gains' command for a state (q, v = 0) with x_d's hip at ``hip``.

    Clip at load 0.5.
    """
    start = startup_schedule(table, model)
    return control_torque(start.gains, np.array([*state, 0.0, 0.0]), np.array([0.0, hip, 0.0,
                                                                               0.0]),
                          bounds(model, 0.5))


def test_lockstep_commands_each_state_with_the_schedule_of_the_previous(
        sagittal: ContactRobot, table: GainTable) -> None:
    """
    The first joint state goes out at once with the newest schedule.

    Then the state of t_k+1 waits for the schedule stamped t_k and uses it, even when a newer one
    is already held.
    """
    controller = make(sagittal, table)
    _desired(controller, 0.5, 0.01)
    np.testing.assert_allclose(feed(controller, 1.0, (0.02, 0.0), now=10.0).command,
                               _with(table, sagittal, (0.02, 0.0), 0.01))
    assert feed(controller, 1.01,
                (0.03, 0.0), now=10.01).command is None  # needs the schedule of 1.0
    assert controller.tick(10.02).command is None
    out = _desired(controller, 1.0, 0.02)
    np.testing.assert_allclose(out.command, _with(table, sagittal, (0.03, 0.0), 0.02))
    assert SCHEDULE_LATE in keys(out, Cleared)
    assert controller.tick(10.015).command is None  # answered: nothing left to time out
    _desired(controller, 1.01, 0.03)
    _desired(controller, 1.02, 0.04)  # a scheduler ahead of the controller: not used for 1.02
    np.testing.assert_allclose(feed(controller, 1.02, (0.04, 0.0), now=10.03).command,
                               _with(table, sagittal, (0.04, 0.0), 0.03))
    np.testing.assert_allclose(feed(controller, 1.03, (0.05, 0.0), now=10.04).command,
                               _with(table, sagittal, (0.05, 0.0), 0.04))


def test_a_lost_schedule_is_reported(sagittal: ContactRobot, table: GainTable) -> None:
    """
    A newer schedule but not the one a waiting joint state needs: commanded, "schedule lost".

    With the newest older one (a transient-local reader lost two in a push in a CI run, and the
    command went out silently on the no-push gains); the next complete one clears it.
    """
    controller = make(sagittal, table)
    _desired(controller, 0.5, 0.01)
    feed(controller, 1.0, (0.02, 0.0), now=10.0)
    _desired(controller, 1.0, 0.02)
    feed(controller, 1.01, (0.03, 0.0), now=10.01)
    assert feed(controller, 1.02, (0.04, 0.0), now=10.02).command is None  # needs 1.01: lost
    out = _desired(controller, 1.02, 0.05)
    np.testing.assert_allclose(out.command, _with(table, sagittal, (0.04, 0.0), 0.02))
    assert SCHEDULE_LOST in keys(out, Problem)
    assert SCHEDULE_LATE in keys(out, Cleared)
    out = feed(controller, 1.03, (0.05, 0.0), now=10.03)
    np.testing.assert_allclose(out.command, _with(table, sagittal, (0.05, 0.0), 0.05))
    assert SCHEDULE_LOST in keys(out, Cleared)


def test_schedule_timeout_commands_with_the_newest(sagittal: ContactRobot,
                                                   table: GainTable) -> None:
    """
    Without the previous state's schedule the command goes out after schedule_timeout.

    Reported late.
    """
    controller = make(sagittal, table, stale_periods=10)
    _desired(controller, 0.5, 0.01)
    feed(controller, 1.0, (0.02, 0.0), now=10.0)
    assert feed(controller, 1.01, (0.02, 0.0), now=10.01).command is None
    assert controller.tick(10.059).command is None
    late = controller.tick(10.06)
    np.testing.assert_allclose(late.command, _with(table, sagittal, (0.02, 0.0), 0.01))
    assert SCHEDULE_LATE in keys(late, Problem)
    assert controller.tick(10.07).command is None


def test_newer_joint_state_replaces_a_waiting_one(sagittal: ContactRobot,
                                                  table: GainTable) -> None:
    """
    A joint state arriving while one waits is commanded at once (late).

    The older one is dropped.
    """
    controller = make(sagittal, table)
    _desired(controller, 0.5, 0.0)
    feed(controller, 1.0, (0.02, 0.0), now=10.0)
    assert feed(controller, 1.01, (0.02, 0.0), now=10.01).command is None
    out = feed(controller, 1.02, (0.03, 0.0), now=10.02)
    np.testing.assert_allclose(out.command, _with(table, sagittal, (0.03, 0.0), 0.0))
    assert SCHEDULE_LATE in keys(out, Problem)
    assert controller.tick(10.03).command is None  # the replaced state is never commanded


def test_realtime_commands_at_once_with_the_newest_and_falls_back_when_it_is_old(
        sagittal: ContactRobot, table: GainTable) -> None:
    """
    Realtime: no waiting; the newest schedule is used.

    Unless it is more than schedule_age_periods periods older than the joint state: then the
    startup schedule (reported).
    """
    controller = make(sagittal, table, mode='realtime', schedule_age_periods=3)
    _desired(controller, 1.0, 0.05)
    np.testing.assert_allclose(
        feed(controller, 1.0, (0.02, 0.0)).command, _with(table, sagittal, (0.02, 0.0), 0.05))
    _desired(controller, 1.01, 0.06)
    np.testing.assert_allclose(
        feed(controller, 1.01, (0.02, 0.0)).command, _with(table, sagittal, (0.02, 0.0), 0.06))
    ok = feed(controller, 1.035, (0.02, 0.0))
    np.testing.assert_allclose(ok.command, _with(table, sagittal, (0.02, 0.0), 0.06))
    assert SCHEDULE_STALE in keys(ok, Cleared)
    stale = feed(controller, 1.05, (0.02, 0.0))
    start = startup_schedule(table, sagittal)
    np.testing.assert_allclose(
        stale.command,
        control_torque(start.gains, np.array([0.02, 0, 0, 0]), start.desired,
                       bounds(sagittal, 0.5)))
    assert SCHEDULE_STALE in keys(stale, Problem)
    _desired(controller, 1.06, 0.07)
    fresh = feed(controller, 1.06, (0.02, 0.0))
    np.testing.assert_allclose(fresh.command, _with(table, sagittal, (0.02, 0.0), 0.07))
    assert SCHEDULE_STALE in keys(fresh, Cleared)


def test_stamped_gains_pair_with_the_desired_state_of_their_stamp(sagittal: ContactRobot,
                                                                  table: GainTable) -> None:
    """
    Stamped gains and desired states pair by stamp whichever arrives first.

    A joint state waiting for that schedule is commanded when it is complete.
    """
    controller = make(sagittal, table)

    def gains(matrix: np.ndarray, stamp_ns: int) -> Output:
        return controller.on_gains(
            [*gain_labels(JOINTS, STATES), stamp_label(stamp_ns)], [2, 4, 1], list(matrix.ravel()),
            0)

    gains(K, 500_000_000)
    _desired(controller, 0.5, 0.0)
    np.testing.assert_array_equal(controller.schedule.gains, K)
    feed(controller, 1.0, (0.02, 0.0), now=10.0)
    assert feed(controller, 1.01, (0.02, 0.0), now=10.01).command is None
    assert _desired(controller, 1.0, 0.01).command is None  # its gains are not there yet
    gains(3 * K, 1_010_000_000)  # the next schedule's gains, early: they wait for their own stamp
    out = gains(2 * K, 1_000_000_000)
    x, x_d = np.array([0.02, 0.0, 0.0, 0.0]), np.array([0.0, 0.01, 0.0, 0.0])
    np.testing.assert_allclose(out.command, control_torque(2 * K, x, x_d, bounds(sagittal, 0.5)))
    _desired(controller, 1.01, 0.0)
    np.testing.assert_array_equal(controller.schedule.gains, 3 * K)


def test_unstamped_gains_apply_at_once(sagittal: ContactRobot, table: GainTable) -> None:
    """Gains without a stamp (another scheduler) replace the gains of every schedule held."""
    controller = make(sagittal, table)
    publish_gains(controller, K)
    _desired(controller, 0.5, 0.0)
    publish_gains(controller, 2 * K)
    np.testing.assert_array_equal(controller.schedule.gains, 2 * K)
    _desired(controller, 0.6, 0.0)
    np.testing.assert_array_equal(controller.schedule.gains, 2 * K)


def test_nothing_is_published_before_the_first_joint_state(sagittal: ContactRobot,
                                                           table: GainTable) -> None:
    """No joint state yet: the timer publishes nothing and reports nothing."""
    assert make(sagittal, table).tick(100.0) == Output(None)


def test_stale_joint_states_damping_then_zero_then_recovery(sagittal: ContactRobot,
                                                            table: GainTable) -> None:
    """
    Stale → u_d − D v_last (u_d = 0 here) clipped with the stale foot load.

    u_d once v_last is too old; a new state recovers.
    """
    controller = make(sagittal, table, damping=400.0)
    feed(controller, 1.0, (0.0, 0.0), (0.1, -0.2), now=10.0, wrench_z=sagittal.weight)
    assert controller.tick(10.049).command is None
    out = controller.tick(10.05)
    np.testing.assert_allclose(out.command,
                               [-50 * 0.5 * 0.95, 80.0])  # ankle -40 clipped at the stale load
    assert STALE in keys(out, Problem)
    assert controller.tick(10.199).command.tolist() != [0.0, 0.0]
    assert controller.tick(10.201).command.tolist() == [0.0, 0.0]
    out = feed(controller, 0.5, (0.0, 0.0), now=10.3)  # resynchronised: an older stamp is accepted
    assert out.command is not None and STALE in keys(out, Cleared)
    assert controller.tick(10.31).command is None


def test_the_damping_fallback_keeps_the_desired_efforts(sagittal: ContactRobot,
                                                        table: GainTable) -> None:
    """
    Stale → u_d − D v_last while v_last is fresh.

    Then u_d alone (a knee preload is not dropped).
    """
    controller = make(sagittal, table, damping=10.0)
    controller.on_desired(1.0, list(JOINTS), [0.0, 0.0], [0.0, 0.0], [3.0, -2.0])
    feed(controller, 1.0, (0.0, 0.0), (0.1, -0.2), now=10.0, wrench_z=sagittal.weight)
    np.testing.assert_allclose(controller.tick(10.05).command, [3.0 - 1.0, -2.0 + 2.0])
    np.testing.assert_allclose(controller.tick(10.201).command, [3.0, -2.0])


def test_staleness_is_judged_on_the_ros_clock(sagittal: ContactRobot, table: GainTable) -> None:
    """
    A lockstep simulator waiting on a slow loop freezes sim time.

    Long wall gaps are not stale, while the same gap on the ROS clock is.
    """
    controller = make(sagittal, table, fallback='zero')
    controller.on_joint_state(1.0, ['ankle', 'hip'], [0.0, 0.0], [0.0, 0.0], now=10.0, clock=1.0)
    assert controller.tick(15.0, clock=1.0).command is None
    assert controller.tick(15.0, clock=1.05).command.tolist() == [0.0, 0.0]


def test_zero_fallback(sagittal: ContactRobot, table: GainTable) -> None:
    """The fallback 'zero' commands zero torque as soon as the joint states are stale."""
    controller = make(sagittal, table, fallback='zero')
    feed(controller, 1.0, (0.0, 0.0), (0.1, -0.2), now=10.0)
    assert controller.tick(10.05).command.tolist() == [0.0, 0.0]


def test_invalid_joint_states_do_not_keep_the_stream_alive(sagittal: ContactRobot,
                                                           table: GainTable) -> None:
    """Only valid joint states reset the stale timer."""
    controller = make(sagittal, table)
    feed(controller, 1.0, (0.0, 0.0), now=10.0)
    controller.on_joint_state(1.01, list(JOINTS), [math.nan, 0.0], [0.0, 0.0], 10.04)
    assert STALE in keys(controller.tick(10.05), Problem)


def test_non_finite_torque_is_replaced_by_zeros(sagittal: ContactRobot, table: GainTable) -> None:
    """
    Finite but huge gains whose product is inf − inf give zeros.

    And a 'torque not finite' report.
    """
    controller = make(sagittal, table)
    publish_gains(controller, np.array([[1e308, 1e308, 0, 0], [0, 0, 0, 0]]))
    out = feed(controller, 1.0, (10.0, -10.0))
    assert out.command.tolist() == [0.0, 0.0] and TORQUE_NOT_FINITE in keys(out, Problem)
    out = feed(controller, 1.01, (0.0, 0.0))
    assert TORQUE_NOT_FINITE in keys(out, Cleared)


def test_desired_efforts_are_u_d(sagittal: ContactRobot, table: GainTable) -> None:
    """
    The desired state's efforts are u_d of u = u_d − K(x − x_d), matched by name.

    None at all means zeros; a wrong count or a non-finite one rejects the desired state.
    """
    controller = make(sagittal, table)
    publish_gains(controller, K)
    controller.on_desired(1.0, ['hip', 'ankle'], [0.0, 0.0], [0.0, 0.0], [7.0, -3.0])
    np.testing.assert_array_equal(controller.schedule.efforts, [-3.0, 7.0])
    x = np.array([0.001, -0.002, 0.0, 0.01])
    out = feed(controller, 1.0, (0.001, -0.002), (0.0, 0.01), wrench_z=sagittal.weight)
    np.testing.assert_allclose(
        out.command,
        control_torque(K, x, np.zeros(4), bounds(sagittal, 1.0),
                       desired_effort=np.array([-3.0, 7.0])))
    assert out.command[1] == pytest.approx(7.0 - K[1] @ x)
    for efforts, reason in (([1.0], '2 names but 1 efforts'), ([math.nan, 0.0], 'non-finite')):
        bad = controller.on_desired(1.5, list(JOINTS), [0.0, 0.0], [0.0, 0.0], efforts)
        assert keys(bad, Problem) == {DESIRED_REJECTED} and reason in bad.events[0].message
    np.testing.assert_array_equal(controller.schedule.efforts, [-3.0, 7.0])
    controller.on_desired(2.0, list(JOINTS), [0.0, 0.0], [0.0, 0.0], [])
    np.testing.assert_array_equal(controller.schedule.efforts, [0.0, 0.0])


@pytest.fixture(scope='module')
def lateral_table() -> GainTable:
    """Return an upright-LQR impulse table of the lateral model (u_d: the knees' upright force)."""
    return upright_lqr_tables(robot('lateral'))[PushKind.IMPULSE]


def test_each_foot_clips_its_own_joints() -> None:
    """
    Two feet: each foot's ankle is clipped by.

    That foot's normal force (lever: the sole half-width about the ankle's roll axis), the knees
    and hips only by their actuators; a foot off the ground (normal 0) gives its ankle nothing; a
    stale foot falls back to half its upright load alone (realtime: no waiting for a wrench).
    """
    lateral = robot('lateral')
    controller = SafeController(
        ControllerSettings(**_lateral_settings(lateral), mode='realtime'), lateral,
        startup_schedule(upright_lqr_tables(lateral)[PushKind.IMPULSE], lateral))
    names = list(lateral.joint_names)
    n = lateral.nu
    controller.on_gains(list(gain_labels(lateral.joint_names, lateral.state_names)), [n, 2 * n],
                        list(np.eye(n, 2 * n).ravel() * 1e4),
                        0)  # u_i = u_d,i − 1e4 x_i: saturates
    controller.on_desired(10.0, names, [0.0] * n, [0.0] * n,
                          [0.0] * n)  # stamped ahead: no waiting
    controller.on_foot_wrench('left_foot', 1.0, (0.0, 0.0, 300.0, 0.0, 0.0, 0.0))
    controller.on_foot_wrench('right_foot', 1.0, (0.0, 0.0, 0.0, 0.0, 0.0, 0.0))
    out = controller.on_joint_state(1.0, names, [-1.0] * n, [0.0] * n, 0.0)
    expected = lateral.effort_limit.copy()  # joints on no foot: their actuator limit
    expected[names.index('left_ankle')] = 0.95 * 0.05 * 300.0
    expected[names.index('right_ankle')] = 0.0
    np.testing.assert_allclose(out.command, expected)
    assert FOOT_STALE in keys(out, Cleared)
    stale = controller.on_joint_state(1.0 + 6 * lateral.spec.control_period, names, [-1.0] * n,
                                      [0.0] * n, 0.0)
    upright = Statics(lateral).upright.wrenches
    expected[names.index('left_ankle')] = 0.95 * 0.05 * min(300.0, 0.5 * upright['left_foot'][2])
    np.testing.assert_allclose(stale.command, expected)
    problem = next(e for e in stale.events if isinstance(e, Problem) and e.key == FOOT_STALE)
    assert 'left_foot, right_foot' in problem.message


def _lateral_settings(lateral: ContactRobot) -> dict[str, object]:
    return {'model': str(lateral.spec.path), 'joints': lateral.joint_names,
            'control_period': lateral.spec.control_period, 'foot_load_timeout': 5}


def test_lateral_startup_holds_the_knees(lateral_table: GainTable) -> None:
    """At upright rest the lateral controller's first command is u_d: the knees' upright force."""
    lateral = robot('lateral')
    controller = SafeController(ControllerSettings(**_lateral_settings(lateral)), lateral,
                                startup_schedule(lateral_table, lateral))
    for foot, wrench in Statics(lateral).upright.wrenches.items():
        controller.on_foot_wrench(foot, 1.0, wrench)
    out = controller.on_joint_state(1.0, list(lateral.joint_names), [0.0] * lateral.nu,
                                    [0.0] * lateral.nu, 0.0)
    np.testing.assert_allclose(out.command, Statics(lateral).upright.efforts, atol=1e-9)
    assert out.command[lateral.joint_names.index('left_knee')] == pytest.approx(192.4, abs=0.1)


# --- fuzzing -------------------------------------------------------------------------------------

HOSTILE = st.one_of(st.floats(allow_nan=True, allow_infinity=True),
                    st.sampled_from([1e308, -1e308, 1e-308]))


@hsettings(max_examples=300, deadline=None)
@given(gains=st.lists(HOSTILE, min_size=8,
                      max_size=8), state=st.lists(HOSTILE, min_size=4, max_size=4),
       desired=st.lists(HOSTILE, min_size=4, max_size=4), load=HOSTILE, stamp=st.floats(-1e9, 1e9),
       now=st.floats(0.0, 1e9))
def test_commands_are_always_finite_and_within_limits(sagittal: ContactRobot, table: GainTable,
                                                      gains: list[float], state: list[float],
                                                      desired: list[float], load: float,
                                                      stamp: float, now: float) -> None:
    """
    Whatever K, x, x_d, load and times arrive.

    Every command is finite and within ±effort limits.
    """
    controller = make(sagittal, table, joints=('hip', 'ankle'))
    limit = sagittal.effort_limit[::-1]
    publish_gains(controller, np.array(gains).reshape(2, 4))
    outputs = [
        controller.on_foot_wrench('foot', stamp, (0.0, 0.0, load, 0.0, 0.0, 0.0)),
        controller.on_desired(stamp, list(JOINTS), desired[:2], desired[2:]),
        controller.on_joint_state(stamp, list(JOINTS), state[:2], state[2:], now),
        controller.tick(now + 1.0),
        controller.tick(now + 10.0),
    ]
    for out in outputs:
        if out.command is not None:
            assert np.all(np.isfinite(out.command)) and np.all(np.abs(out.command) <= limit)


@hsettings(max_examples=200, deadline=None)
@given(gains=st.lists(st.floats(-1e308, 1e308), min_size=8, max_size=8),
       state=st.lists(st.floats(-1e308, 1e308), min_size=4, max_size=4),
       desired=st.lists(st.floats(-1e308, 1e308), min_size=4, max_size=4))
def test_finite_inputs_are_always_commanded_within_limits(
        sagittal: ContactRobot, table: GainTable, gains: list[float], state: list[float],
        desired: list[float]) -> None:
    """
    Finite (possibly huge) inputs are all accepted and give control_torque's value or zeros.

    When it overflows.
    """
    controller = make(sagittal, table)
    assert not keys(publish_gains(controller, np.array(gains).reshape(2, 4)), Problem)
    controller.on_desired(1.0, list(JOINTS), desired[:2], desired[2:])
    out = controller.on_joint_state(1.0, list(JOINTS), state[:2], state[2:], 0.0)
    with np.errstate(all='ignore'):
        expected = control_torque(
            np.array(gains).reshape(2, 4), np.array(state), np.array(desired),
            bounds(sagittal, 0.5))
    if np.all(np.isfinite(expected)):
        np.testing.assert_array_equal(out.command, expected)
    else:
        assert out.command.tolist() == [0.0, 0.0] and TORQUE_NOT_FINITE in keys(out, Problem)
