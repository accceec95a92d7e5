"""
Gain scheduling from push estimates (core.scheduling, no DDS).

On the shipped sagittal tables.
"""
from __future__ import annotations

from dataclasses import replace
import math
from pathlib import Path

from balance_ros.core.control.gain_table import GainTable, load_table
from balance_ros.core.control.lqr_tables import upright_lqr_tables
from balance_ros.core.control.scheduling import (
    GainScheduler, running_gate, SchedulerSettings, TableSchedule,
)
from balance_ros.core.errors import ConfigError, TableError
from balance_ros.core.io.interfaces import PushEstimate
from balance_ros.core.model.contact_robot import ContactRobot
from balance_ros.core.model.push import PushKind
from balance_ros.core.optimization.statics import Statics
from factory import robot
import numpy as np
import pytest

REST = SchedulerSettings().rest_height


@pytest.fixture(scope='module')
def sagittal() -> ContactRobot:
    """Return the sagittal model file's robot."""
    return robot('sagittal')


@pytest.fixture(scope='module')
def tables(repo_root: Path, sagittal: ContactRobot) -> dict[PushKind, GainTable]:
    """Return the shipped tables, loaded once."""
    return {kind: load_table(repo_root / 'gain_tables' / f'sagittal_{kind.value}.json', sagittal)
            for kind in PushKind}


def _scheduler(model: ContactRobot, tables: dict[PushKind, GainTable],
               **settings: object) -> GainScheduler:
    return GainScheduler(model, SchedulerSettings(**settings), tables[PushKind.IMPULSE],
                         tables[PushKind.CONSTANT])


def _estimate(stamp: float, kind: PushKind | None, size: float = 0.0, height: float = 0.0,
              direction: float = 0.0, force: float = 0.0, elapsed: float = 0.0) -> PushEstimate:
    return PushEstimate(stamp, kind, size, height, direction, force, size, elapsed)


def _assert_lookup(schedule: TableSchedule, table: GainTable, size: float, height: float,
                   direction: float) -> None:
    expected = table.lookup(size, height, direction)
    assert schedule.kind is table.kind
    np.testing.assert_array_equal(schedule.gains, expected.gains)
    np.testing.assert_array_equal(schedule.desired, expected.desired)
    np.testing.assert_array_equal(schedule.efforts, expected.u_desired)
    assert schedule.clamped == expected.clamped
    assert (schedule.recovered_paper, schedule.recovered_physical) == (expected.recovered_paper,
                                                                       expected.recovered_physical)


def test_no_push_is_the_impulse_table_at_size_zero(sagittal: ContactRobot, tables: dict) -> None:
    """No push (and the startup schedule): the impulse table at size 0 at rest_height, forward."""
    scheduler = _scheduler(sagittal, tables, rest_height=0.5)
    for schedule in (scheduler.rest(),
                     scheduler.schedule(_estimate(1.0, None, height=1.3, direction=math.pi))):
        _assert_lookup(schedule, tables[PushKind.IMPULSE], 0.0, 0.5, 0.0)
        assert schedule.reason == 'no push' and schedule.clamped == () and schedule.recovers
    assert not np.array_equal(scheduler.rest().gains, _scheduler(sagittal, tables).rest().gains)


@pytest.mark.parametrize('kind, size, height, direction',
                         [(PushKind.IMPULSE, 3.7, 0.8, 0.0),
                          (PushKind.IMPULSE, 0.25, 1.3, math.pi),
                          (PushKind.IMPULSE, 9.0, 1.1, -math.pi),
                          (PushKind.CONSTANT, 12.5, 0.6, 0.0),
                          (PushKind.CONSTANT, 33.0, 1.45, math.pi),
                          (PushKind.CONSTANT, 5.0, 1.1, 0.0), ])
def test_running_push_uses_its_table(sagittal: ContactRobot, tables: dict, kind: PushKind,
                                     size: float, height: float, direction: float) -> None:
    """
    A running impulse uses the impulse table, a constant push the constant table.

    Interpolated exactly as GainTable.lookup does at the estimate's size, height and direction.
    """
    scheduler = _scheduler(sagittal, tables)
    schedule = scheduler.schedule(
        _estimate(2.0, kind, size, height, direction, force=30.0, elapsed=0.05))
    _assert_lookup(schedule, tables[kind], size, height, direction)
    assert (schedule.size, schedule.height, schedule.direction) == (size, height, direction)
    assert schedule.reason == ('impulse running' if kind is PushKind.IMPULSE else 'constant push')


def test_a_weak_running_push_is_served_as_constant_until_its_force_exceeds_the_gate(
        sagittal: ContactRobot, tables: dict) -> None:
    """
    A running push's schedule: the constant table at its force while it stays within the gate.

    From its first force above ``running_constant_force`` to its end the impulse table at its
    running impulse, even once the force falls back (a released impulse's decaying estimate);
    the next push starts afresh, and gate 0 gives the impulse table always.
    """
    scheduler = _scheduler(sagittal, tables, running_constant_force=(30.0,))
    impulse, constant = tables[PushKind.IMPULSE], tables[PushKind.CONSTANT]
    onset = 1.0

    def running(stamp: float, force: float, start: float = onset) -> TableSchedule:
        return scheduler.schedule(_estimate(stamp, PushKind.IMPULSE, max(force * 0.1, 0.2), 1.2,
                                            math.pi, force=force, elapsed=stamp - start))

    for stamp, force in ((1.01, 22.0), (1.02, 30.0), (1.03, 27.5)):
        schedule = running(stamp, force)
        _assert_lookup(schedule, constant, force, 1.2, math.pi)
        assert schedule.reason == 'push running (not yet classified): constant table at its force'
    for stamp, force in ((1.04, 30.5), (1.05, 60.0), (1.12, 12.0)):
        schedule = running(stamp, force)
        _assert_lookup(schedule, impulse, max(force * 0.1, 0.2), 1.2, math.pi)
        assert schedule.reason == 'impulse running'
    _assert_lookup(running(2.01, 12.0, start=2.0), constant, 12.0, 1.2, math.pi)
    never = _scheduler(sagittal, tables, running_constant_force=())
    _assert_lookup(never.schedule(_estimate(1.01, PushKind.IMPULSE, 0.2, 1.2, 0.0, force=2.0,
                                            elapsed=0.01)), impulse, 0.2, 1.2, 0.0)


def test_the_running_gate_is_linear_around_the_circle_between_its_directions() -> None:
    """N gates stand at the directions 2 pi i / n; one gate is every direction's; none is 0."""
    gates = (10.0, 20.0, 30.0, 40.0)  # at 0, pi/2, pi, 3 pi/2
    for direction, gate in ((0.0, 10.0), (math.pi / 4, 15.0), (math.pi, 30.0),
                            (-math.pi / 4, 25.0), (7 * math.pi / 4, 25.0),
                            (2 * math.pi + math.pi / 2, 20.0), (-math.pi, 30.0)):
        assert running_gate(gates, direction) == pytest.approx(gate), direction
    assert running_gate((38.0,), 1.234) == pytest.approx(38.0)
    assert running_gate((), 0.5) == 0.0


def test_a_running_push_meets_the_gate_of_its_direction(sagittal: ContactRobot,
                                                        tables: dict) -> None:
    """Gates 40 N forward and 25 N backward: a running 30 N push is constant forward only."""
    impulse, constant = tables[PushKind.IMPULSE], tables[PushKind.CONSTANT]
    scheduler = _scheduler(sagittal, tables, running_constant_force=(40.0, 25.0))
    for onset, direction, table, size in ((1.0, 0.0, constant, 30.0),
                                          (2.0, math.pi, impulse, 3.0)):
        schedule = scheduler.schedule(_estimate(onset + 0.01, PushKind.IMPULSE, 3.0, 1.2,
                                                direction, force=30.0, elapsed=0.01))
        _assert_lookup(schedule, table, size, 1.2, direction)


def test_ended_impulse_is_held_then_expires(sagittal: ContactRobot, tables: dict) -> None:
    """
    After an impulse ends (force 0).

    Its gains stay for impulse_hold seconds from the first estimate that shows it ended, then the
    size-0 gains return; a new push resets the hold.
    """
    scheduler = _scheduler(sagittal, tables, impulse_hold=0.5)
    impulse = tables[PushKind.IMPULSE]
    onset = 1.0
    running = scheduler.schedule(
        _estimate(1.05, PushKind.IMPULSE, 4.0, 1.1, 0.0, force=40.0, elapsed=0.05))
    _assert_lookup(running, impulse, 4.0, 1.1, 0.0)
    for stamp in (1.12, 1.4, 1.61):
        held = scheduler.schedule(
            _estimate(stamp, PushKind.IMPULSE, 4.2, 1.05, 0.0, elapsed=stamp - onset))
        _assert_lookup(held, impulse, 4.2, 1.05, 0.0)
        assert held.reason.startswith('last impulse held')
    expired = scheduler.schedule(_estimate(1.62, PushKind.IMPULSE, 4.2, 1.05, 0.0, elapsed=0.62))
    _assert_lookup(expired, impulse, 0.0, REST, 0.0)
    assert expired.reason == 'impulse hold expired'
    # the next impulse (seen only once it has ended) is held afresh
    again = scheduler.schedule(_estimate(2.5, PushKind.IMPULSE, 6.0, 0.5, math.pi, elapsed=0.2))
    _assert_lookup(again, impulse, 6.0, 0.5, math.pi)
    _assert_lookup(
        scheduler.schedule(_estimate(2.99, PushKind.IMPULSE, 6.0, 0.5, math.pi, elapsed=0.69)),
        impulse, 6.0, 0.5, math.pi)
    late = _estimate(3.0, PushKind.IMPULSE, 6.0, 0.5, math.pi, elapsed=0.7)
    assert scheduler.schedule(late).reason == 'impulse hold expired'
    # a running push in between restarts the hold
    scheduler.schedule(_estimate(3.5, PushKind.IMPULSE, 2.0, 0.5, 0.0, force=20.0, elapsed=0.0))
    held = scheduler.schedule(_estimate(3.9, PushKind.IMPULSE, 2.0, 0.5, 0.0, elapsed=0.4))
    assert held.reason.startswith('last impulse held')


def test_an_ended_constant_push_blends_into_the_next_schedule(sagittal: ContactRobot,
                                                              tables: dict) -> None:
    """
    After a constant push ends, release_blend (0.1 s) moves its last schedule to the rest one.

    Linearly by the time since the first estimate after it ended: that estimate gets the push's
    own schedule, 0.05 s later the midpoint, from 0.1 s the rest schedule.  A push running during
    the blend gets its own schedule at once and ends the blend; with release_blend 0 the rest
    schedule comes at once.
    """
    constant, impulse = tables[PushKind.CONSTANT], tables[PushKind.IMPULSE]
    last = constant.lookup(30.0, 1.4, 0.0)
    rest = impulse.lookup(0.0, REST, 0.0)

    def pushed(scheduler: GainScheduler) -> None:
        for stamp in (5.0, 5.01):
            scheduler.schedule(_estimate(stamp, PushKind.CONSTANT, 30.0, 1.4, 0.0, force=30.0,
                                         elapsed=stamp - 1.0))

    scheduler = _scheduler(sagittal, tables, release_blend=0.1)
    pushed(scheduler)
    for stamp, weight in ((5.02, 0.0), (5.07, 0.5), (5.11, 0.9)):
        blended = scheduler.schedule(_estimate(stamp, None))
        np.testing.assert_allclose(blended.gains, (1 - weight) * last.gains + weight * rest.gains)
        np.testing.assert_allclose(blended.desired,
                                   (1 - weight) * last.desired + weight * rest.desired)
        np.testing.assert_allclose(blended.efforts,
                                   (1 - weight) * last.u_desired + weight * rest.u_desired)
        assert 'blended from the constant push that ended' in blended.reason
        assert blended.kind is PushKind.IMPULSE and blended.size == 0.0
    _assert_lookup(scheduler.schedule(_estimate(5.12, None)), impulse, 0.0, REST, 0.0)
    pushed(scheduler)
    scheduler.schedule(_estimate(5.02, None))
    running = scheduler.schedule(_estimate(5.03, PushKind.IMPULSE, 2.0, 1.1, 0.0, force=20.0,
                                           elapsed=0.0))
    _assert_lookup(running, impulse, 2.0, 1.1, 0.0)
    _assert_lookup(scheduler.schedule(_estimate(5.04, None)), impulse, 0.0, REST, 0.0)
    at_once = _scheduler(sagittal, tables)
    pushed(at_once)
    _assert_lookup(at_once.schedule(_estimate(5.02, None)), impulse, 0.0, REST, 0.0)


def test_zero_hold_drops_the_ended_impulse_at_once(sagittal: ContactRobot, tables: dict) -> None:
    """With impulse_hold 0 an ended impulse gives the size-0 gains."""
    scheduler = _scheduler(sagittal, tables, impulse_hold=0.0)
    schedule = scheduler.schedule(_estimate(1.2, PushKind.IMPULSE, 4.0, 1.1, 0.0, elapsed=0.2))
    _assert_lookup(schedule, tables[PushKind.IMPULSE], 0.0, REST, 0.0)


@pytest.mark.parametrize('kind, size, height, direction, clamped',
                         [(PushKind.IMPULSE, 40.0, 1.1, 0.0, ('size', )),
                          (PushKind.IMPULSE, 3.0, 0.2, 0.0, ('height', )),
                          (PushKind.IMPULSE, 3.0, 1.1, 0.4, ('direction', )),
                          (PushKind.CONSTANT, 90.0, 0.3, math.pi, ('size', 'height')),
                          (PushKind.CONSTANT, -2.0, 1.1, 0.0, ('size', )), ])
def test_push_outside_the_table_is_clamped(sagittal: ContactRobot, tables: dict, kind: PushKind,
                                           size: float, height: float, direction: float,
                                           clamped: tuple[str, ...]) -> None:
    """A push outside a table's grid is looked up at the edge and the clamped fields reported."""
    schedule = _scheduler(sagittal,
                          tables).schedule(_estimate(1.0, kind, size, height, direction,
                                                     force=1.0))
    assert schedule.clamped == clamped
    _assert_lookup(schedule, tables[kind], size, height, direction)


def test_non_recovering_region_is_flagged(sagittal: ContactRobot, tables: dict) -> None:
    """
    A push whose table entries do not recover says so.

    One inside the recovering region does not.
    """
    scheduler = _scheduler(sagittal, tables)
    bad = [e for e in tables[PushKind.CONSTANT].entries if not e.recovered_physical][0]
    schedule = scheduler.schedule(
        _estimate(1.0, PushKind.CONSTANT, bad.size, bad.height, bad.direction, force=1.0))
    assert not schedule.recovers
    assert scheduler.schedule(_estimate(1.1, PushKind.CONSTANT, 5.0, 1.1, 0.0, force=5.0)).recovers


def test_command_order(sagittal: ContactRobot, tables: dict) -> None:
    """Gains and desired state are permuted to the joints parameter's order, rows and columns."""
    scheduler = _scheduler(sagittal, tables, joints=('hip', 'ankle'))
    schedule = scheduler.schedule(_estimate(1.0, PushKind.CONSTANT, 30.0, 1.0, 0.0, force=30.0))
    gains, desired, efforts = scheduler.in_command_order(schedule)
    assert scheduler.state_names == ('hip.position', 'ankle.position', 'hip.velocity',
                                     'ankle.velocity')
    model_states = sagittal.state_names
    for r, effort in enumerate(('hip', 'ankle')):
        for c, state in enumerate(scheduler.state_names):
            assert gains[r, c] == schedule.gains[sagittal.joint_names.index(effort),
                                                 model_states.index(state)]
    assert desired.tolist() == [
        schedule.desired[model_states.index(s)] for s in scheduler.state_names
    ]
    assert efforts.tolist() == [
        schedule.efforts[sagittal.joint_names.index(j)] for j in ('hip', 'ankle')
    ]
    same = _scheduler(sagittal, tables)  # joints empty: the model file's order
    assert same.joints == sagittal.joint_names
    np.testing.assert_array_equal(same.in_command_order(schedule)[0], schedule.gains)


def test_stamps(sagittal: ContactRobot, tables: dict) -> None:
    """
    An older estimate is scheduled but flagged; a stamp that is no time raises ConfigError.

    Time going back restarts an impulse hold.
    """
    scheduler = _scheduler(sagittal, tables, impulse_hold=0.5)
    scheduler.schedule(_estimate(2.0, None))
    scheduler.schedule(_estimate(2.0, None))
    assert not scheduler.out_of_order
    _assert_lookup(
        scheduler.schedule(_estimate(1.99, PushKind.CONSTANT, 10.0, 1.1, 0.0, force=10.0)),
        tables[PushKind.CONSTANT], 10.0, 1.1, 0.0)
    assert scheduler.out_of_order
    for stamp in (-0.01, 2.0**31):
        with pytest.raises(ConfigError, match='not a time'):
            scheduler.schedule(_estimate(stamp, None))
    scheduler.schedule(_estimate(5.0, PushKind.IMPULSE, 3.0, 1.1, 0.0, elapsed=0.2))
    late = _estimate(5.6, PushKind.IMPULSE, 3.0, 1.1, 0.0, elapsed=0.8)
    assert scheduler.schedule(late).reason == 'impulse hold expired'
    held = scheduler.schedule(_estimate(1.0, PushKind.IMPULSE, 3.0, 1.1, 0.0, elapsed=0.3))
    assert held.reason.startswith('last impulse held') and scheduler.out_of_order


@pytest.mark.parametrize('field, value', [('impulse_hold', -1.0), ('impulse_hold', math.inf),
                                          ('release_blend', -0.1), ('rest_height', math.nan),
                                          ('joints', ('hip', 'hip'))])
def test_settings_validation_names_the_parameter(field: str, value: object) -> None:
    """Bad settings raise ConfigError naming the parameter."""
    with pytest.raises(ConfigError, match=f"'{field}'"):
        SchedulerSettings(**{field: value})


def test_joints_must_be_the_models(sagittal: ContactRobot, tables: dict) -> None:
    """The joints parameter must name every model joint once."""
    with pytest.raises(ConfigError, match="'joints'"):
        _scheduler(sagittal, tables, joints=('ankle', 'knee'))


def test_tables_are_checked(sagittal: ContactRobot, tables: dict) -> None:
    """
    Wrong tables raise TableError naming the file.

    Swapped tables, a table made for another URDF or in another state order raise TableError
    naming the file.
    """
    settings = SchedulerSettings()
    impulse, constant = tables[PushKind.IMPULSE], tables[PushKind.CONSTANT]
    with pytest.raises(TableError, match='sagittal_constant.json.*given as the impulse table'):
        GainScheduler(sagittal, settings, constant, constant)
    with pytest.raises(TableError, match='sagittal_impulse.json.*sha256'):
        GainScheduler(sagittal, settings, replace(impulse, urdf_sha256='0' * 64), constant)
    reordered = replace(constant, states=tuple(reversed(constant.states)))
    with pytest.raises(TableError, match='sagittal_constant.json.*state order'):
        GainScheduler(sagittal, settings, impulse, reordered)


def test_lateral_schedule_carries_the_knee_forces() -> None:
    """
    On the lateral model's upright-LQR tables every schedule holds u_d, the knees' upright force.

    Permuted to the joints parameter like K and x_d; sideways pushes look up without clamping.
    """
    lateral = robot('lateral')
    tables = upright_lqr_tables(lateral)
    joints = tuple(reversed(lateral.joint_names))
    scheduler = GainScheduler(
        lateral,
        SchedulerSettings(model=str(lateral.spec.path), joints=joints,
                          rest_height=lateral.head_height()), tables[PushKind.IMPULSE],
        tables[PushKind.CONSTANT])
    upright = Statics(lateral).upright.efforts
    for estimate in (_estimate(1.0, None),
                     _estimate(1.1, PushKind.IMPULSE, 4.0, 1.0, math.pi / 2, force=40.0),
                     _estimate(1.2, PushKind.CONSTANT, 15.0, 0.5, -math.pi / 2, force=15.0)):
        schedule = scheduler.schedule(estimate)
        np.testing.assert_allclose(schedule.efforts, upright,
                                   rtol=1e-12)  # interpolated between equal entries
        assert schedule.clamped == ()
        _, _, efforts = scheduler.in_command_order(schedule)
        np.testing.assert_array_equal(efforts, schedule.efforts[::-1])
    assert upright[lateral.joint_names.index('left_knee')] > 150.0
