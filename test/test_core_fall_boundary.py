"""The fall boundary over push directions (core.optimization.fall_boundary) and its Fig. 10."""

from __future__ import annotations

import json
import math
from pathlib import Path

from balance_ros.core.errors import ConfigError
from balance_ros.core.model.mirror import mirror_sources
from balance_ros.core.model.push import Push, PushKind
from balance_ros.core.optimization import fall_boundary
from balance_ros.core.optimization.contact_benchmark import load_contact_bench, recovers
from balance_ros.core.optimization.fall_boundary import (
    assemble_boundary, boundary_directions, boundary_jobs, boundary_rows, BoundaryJob, COLUMNS,
    LIMIT,
)
from balance_ros.tools import report
from factory import benchmark_script, CASES, REPO, robot
import numpy as np
import pytest

KINDS = list(PushKind)


def test_directions_go_evenly_around_the_circle() -> None:
    assert boundary_directions(16) == pytest.approx([k * math.pi / 8 for k in range(-7, 9)])
    assert boundary_directions(3) == pytest.approx([-2 * math.pi / 3, 0.0, 2 * math.pi / 3])
    assert boundary_directions(1) == (0.0,)
    with pytest.raises(ConfigError, match='at least one direction'):
        boundary_directions(0)


@pytest.mark.parametrize('case', CASES, ids=lambda c: c.name)
def test_only_a_mirror_symmetric_model_skips_the_mirrored_directions(case) -> None:
    """
    A model with a mirror measures each α < 0 as the mirror image of −α (at the head).

    The others measure every direction; π has no twin; the limit has no impulse job.
    """
    model = robot(case.name)
    directions = boundary_directions(16)
    mirrored = mirror_sources(model, model.head_height(), directions)
    if model.spec.mirror:
        assert mirrored == {d: pytest.approx(-d) for d in directions if -math.pi < d < 0}
    else:
        assert mirrored == {}
    jobs = boundary_jobs(model, directions, KINDS, [*COLUMNS, LIMIT])
    measured = 16 - len(mirrored)
    assert len(jobs) == len(set(jobs)) == measured * (2 * len(COLUMNS) + 1)
    assert {job.direction for job in jobs} == set(directions) - set(mirrored)
    assert not any(job.column == LIMIT and job.kind is PushKind.IMPULSE for job in jobs)
    assert [job.column for job in jobs[:2 * measured]] == ['suite'] * 2 * measured  # longest first
    with pytest.raises(ConfigError, match=r"unknown fall-boundary column\(s\) \['lqr'\]"):
        boundary_jobs(model, directions, KINDS, ['lqr'])


def test_lateral_push_off_the_mirror_plane_has_no_mirror_image() -> None:
    """A push low on the lateral model lands on its left leg, off the mirror plane."""
    model = robot('lateral')
    assert mirror_sources(model, 0.4, (-math.pi / 2, math.pi / 2)) == {}
    assert mirror_sources(model, model.head_height(), (-math.pi / 2, math.pi / 2)) == {
        -math.pi / 2: math.pi / 2}


def synthetic_results(model, directions) -> dict[BoundaryJob, float]:
    """Return a distinct figure for every job: direction index, kind and column encoded."""
    results, columns = {}, [*COLUMNS, LIMIT]
    for job in boundary_jobs(model, directions, KINDS, columns):
        index = directions.index(job.direction)
        results[job] = 100.0 * index + 10.0 * KINDS.index(job.kind) + columns.index(job.column)
    return results


def test_assembled_boundary_mirrors_rows_and_nulls_what_was_not_run() -> None:
    model = robot('3d')
    directions = list(boundary_directions(8))
    results = synthetic_results(model, directions)
    results = {job: value for job, value in results.items() if job.column != 'suite'}
    document = assemble_boundary(model, directions, KINDS, results)
    assert document['model'] == '3d' and document['criterion'] == 'physical'
    for kind in KINDS:
        rows = boundary_rows(document, kind)
        assert [row['direction'] for row in rows] == directions
        for row in rows:
            source = row['mirrored_from'] if row['mirrored_from'] is not None else row['direction']
            assert (row['mirrored_from'] is not None) == (-math.pi < row['direction'] < 0)
            assert row['lqr_upright'] == results[BoundaryJob(kind, source, 'lqr_upright')]
            assert row['scheduled'] == results[BoundaryJob(kind, source, 'scheduled')]
            assert row['suite'] is None
            assert (row[LIMIT] is None) == (kind is PushKind.IMPULSE)
    json.dumps(document, allow_nan=False)


@pytest.mark.parametrize('change, message', [
    (lambda d: d.pop('fall_boundary_impulse'), 'no fall_boundary_impulse list'),
    (lambda d: d['fall_boundary_impulse'][1].update(suite=-1.0), r'\[1\].suite: must be null'),
    (lambda d: d['fall_boundary_impulse'][0].update(scheduled=float('nan')), 'scheduled'),
    (lambda d: d['fall_boundary_impulse'][0].update(lqr_upright=True), 'lqr_upright'),
    (lambda d: d['fall_boundary_impulse'][2].pop('direction'), 'finite direction'),
])
def test_malformed_boundary_documents_are_refused_naming_the_file(change, message) -> None:
    model = robot('3d')
    directions = list(boundary_directions(4))
    document = assemble_boundary(model, directions, KINDS, synthetic_results(model, directions))
    change(document)
    with pytest.raises(ConfigError, match=message) as error:
        boundary_rows(document, PushKind.IMPULSE, 'fb.json')
    assert 'fb.json' in str(error.value)


def test_boundary_table_and_fig10_from_a_document(tmp_path: Path,
                                                  capsys: pytest.CaptureFixture) -> None:
    """The text table lists every direction; balance-report draws Fig. 10 or names a bad file."""
    model = robot('3d')
    directions = list(boundary_directions(16))
    document = assemble_boundary(model, directions, KINDS, synthetic_results(model, directions))
    document['run'] = {'seconds': 1.0, 'jobs': 9, 'workers': 2, 'config': 'c.yaml'}
    text = benchmark_script('recovery').format_boundary(document).splitlines()
    assert sum(line.lstrip().startswith(('+', '-')) and '°' in line for line in text) == 32
    assert any('(mirror of +22.5°)' in line and line.startswith('  -22.5°') for line in text)
    path = tmp_path / 'fb.json'
    path.write_text(json.dumps(document))
    out = tmp_path / 'figures'
    assert report.main(['--fall-boundary', str(path), '--output-dir', str(out)]) == 0
    png = out / 'fig10_fall_boundary.png'
    assert png.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n' and str(png) in capsys.readouterr().out
    path.write_text('{"fall_boundary_constant": []}')
    assert report.main(['--fall-boundary', str(path), '--output-dir', str(out)]) == 2
    assert f'{path}: no fall_boundary_constant list' in capsys.readouterr().err


def test_3d_model_recovers_mirror_images_alike() -> None:
    """
    The upright LQR recovers an impulse exactly where it recovers its mirror image.

    Just inside and outside its boundary at 3π/8 (6.5 N·s, measured by the benchmark with the
    model's clip on the coming load): what lets the benchmark measure one half of the circle.
    """
    bench = load_contact_bench(REPO / 'config' / 'optimize_3d.yaml', with_tables=False)
    lqr = bench.controllers['lqr_upright']
    for size in (6.5, 6.75):
        verdicts = {recovers(bench, lqr, Push(PushKind.IMPULSE, size, bench.head, sign * 3 *
                                              math.pi / 8), 'physical') for sign in (1, -1)}
        assert len(verdicts) == 1, size
    assert recovers(bench, lqr, Push(PushKind.IMPULSE, 6.5, bench.head, 3 * math.pi / 8),
                    'physical')
    assert not recovers(bench, lqr, Push(PushKind.IMPULSE, 6.75, bench.head, 3 * math.pi / 8),
                        'physical')


def test_one_boundary_job_is_the_largest_size_recovered() -> None:
    """The job's figure recovers and one resolution more does not (the forward impulse)."""
    config = str(REPO / 'config' / 'optimize_3d.yaml')
    job = BoundaryJob(PushKind.IMPULSE, 0.0, 'lqr_upright')
    ticks = []

    class Ticks:

        def put(self, tick):
            ticks.append(tick)

    value = fall_boundary.run_boundary_job(config, 'config', job, Ticks())
    assert ticks == [(1, job.label)]
    bench = load_contact_bench(config, with_tables=False)
    lqr = bench.controllers['lqr_upright']
    step = fall_boundary.RESOLUTION[PushKind.IMPULSE]
    assert recovers(bench, lqr, Push(PushKind.IMPULSE, value, bench.head, 0.0), 'physical')
    assert not recovers(bench, lqr, Push(PushKind.IMPULSE, value + step, bench.head, 0.0),
                        'physical')


def test_recovery_refuses_sagittal_options_for_the_3d_boundary(
        capsys: pytest.CaptureFixture) -> None:
    cli = benchmark_script('recovery')
    assert cli.main(['--model', '3d', '--profile', 'realistic']) == 2
    assert 'not options of the 3-D fall boundary' in capsys.readouterr().err
    assert cli.main(['--model', '3d', '--directions', '0', '--workers', '0']) == 2
    assert 'at least one direction' in capsys.readouterr().err


def test_a_static_bound_beyond_what_the_feet_bear_is_refused() -> None:
    """
    The solved 490 N bound at π/8 passes; more push than friction, or more load than weight, fails.

    The feet's wrenches are the solver's for 490.2 N at π/8 (the left foot unloaded).
    """
    from balance_ros.core.optimization.reference_limit import StaticBound
    model = robot('3d')
    wrenches = np.array([[-0.002, 0.001, 0.0, 0.0, 0.0, -5.698],
                         [-452.855, 187.579, 490.166, 5.469, -0.443, 21.305]])

    def bound(size: float, loads: np.ndarray) -> StaticBound:
        return StaticBound(size, math.pi / 8, 'physical', model.q_neutral, np.zeros(model.nu),
                           loads, True, 1, 0.0)

    assert fall_boundary.is_physical(model, bound(490.166, wrenches))
    assert not fall_boundary.is_physical(model, bound(520.0, wrenches))
    assert not fall_boundary.is_physical(model, bound(9325.4, 15.3 * wrenches))
    tipped = wrenches.copy()
    tipped[1, 4] = 0.2 * tipped[1, 2]  # centre of pressure 0.2 m along a 0.1 m half-length sole
    assert not fall_boundary.is_physical(model, bound(490.166, tipped))


def test_a_foot_upside_down_on_its_anchor_is_welded_but_not_aligned() -> None:
    """
    Turned half a turn about the line through the feet, the robot keeps both feet on their anchors.

    The weld error (the rotation error's skew part) is zero there; the static problem's alignment
    rows are −1, which its bounds (≥ 0) refuse, and 1 standing.
    """
    import casadi as ca
    from balance_ros.core.dynamics.contact import ContactDynamics
    from balance_ros.core.optimization.contact_rollout import (
        ContactRolloutFactory, ContactRolloutSettings,
    )
    from balance_ros.core.optimization.reference_limit import StaticProblem
    import pinocchio as pin
    model = robot('3d')
    factory = ContactRolloutFactory(model, ContactRolloutSettings())
    standing = ContactDynamics(model).standing_state()
    anchors = np.array([anchor.translation for _, anchor in standing.anchors])
    assert np.allclose(anchors[:, [0, 2]], 0.0)  # on the y axis: a half turn about it keeps them
    pin_model = model.pin_model
    flipped = np.array(standing.q, dtype=float)
    flipped[pin_model.idx_qs[pin_model.getJointId('base_pitch')]] += math.pi
    data = pin_model.createData()
    pin.framesForwardKinematics(pin_model, data, flipped)
    offset = data.oMf[pin_model.getFrameId(model.contacts[0].name)].translation - anchors[0]
    for axis, name in ((0, 'base_x'), (1, 'base_y'), (2, 'base_z')):  # back onto the anchors
        flipped[pin_model.idx_qs[pin_model.getJointId(name)]] -= offset[axis]
    q, v = ca.SX.sym('q', model.nq), ca.SX.sym('v', model.nv)
    _, wanted, _ = factory.welds(q, v)
    weld_error = ca.Function('weld_error', [q, v], [wanted])
    assert np.allclose(np.array(weld_error(flipped, np.zeros(model.nv))), 0.0, atol=1e-9)
    alignment = StaticProblem(model, factory).alignment
    assert np.array(alignment(flipped)).ravel() == pytest.approx([-1.0, -1.0])
    assert np.array(alignment(standing.q)).ravel() == pytest.approx([1.0, 1.0])
