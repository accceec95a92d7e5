"""
Benchmarks in the node suite's own simulator (no DDS).

The pluggable scheduling step of the closed loop (fixed upright LQR, oracle scheduled), the
mass-error sweep, and the CLI options that run them.
"""
from __future__ import annotations

from dataclasses import replace
import math
from pathlib import Path

from balance_ros.core.control.closed_loop import FixedGains, Oracle, suite_scheduler, true_estimate
from balance_ros.core.control.lqr_tables import upright_lqr_tables
from balance_ros.core.control.scheduling import (
    NOISY_IMPULSE_HOLD, scheduler_sensor_settings, SchedulerSettings,
)
from balance_ros.core.dynamics.profile import load_profile, NOMINAL, with_mass_error
from balance_ros.core.errors import ConfigError
from balance_ros.core.estimation.detectability import DetectionBound
from balance_ros.core.io.run_analysis import PushEpisode, RunSummary
from balance_ros.core.model.contact_robot import load_robot
from balance_ros.core.model.push import direction_vector, IMPULSE_DURATION, Push, PushKind
from balance_ros.core.optimization.benchmark import (
    Bench, benchmark_jobs, case_limits, CLOSED_LOOP, closed_loop_limits, closed_loop_policy,
    closed_loop_verdict, load_bench, mass_error_sweep, PUSH_START, SUITE,
)
from balance_ros.core.parameters import model_tuning, node_settings
from balance_ros.tools import report
from balance_ros.tools.demo import estimator_settings, model_file, sensor_parameters
from factory import benchmark_script, REPO
import numpy as np
import pytest

COARSE = {PushKind.IMPULSE: 1.0, PushKind.CONSTANT: 10.0}
"""A resolution coarse enough for a test (N·s, N)."""
COARSEST = {PushKind.IMPULSE: 5.0, PushKind.CONSTANT: 25.0}
"""Coarser still, for the sweep: about four runs per limit."""


@pytest.fixture(scope='module')
def bench() -> Bench:
    return load_bench(REPO / 'config' / 'optimize_sagittal.yaml')


# ---- the policies

def test_true_estimate_follows_the_push() -> None:
    """No push before the start; the impulse's force while it acts, 0 after, its impulse so far."""
    push = Push(PushKind.IMPULSE, 8.0, 1.4, math.pi, start=1.0)
    assert true_estimate(push, 0.99).kind is None
    running = true_estimate(push, 1.0 + IMPULSE_DURATION / 2)
    assert (running.kind, running.size, running.height, running.direction) == (PushKind.IMPULSE,
                                                                               8.0, 1.4, math.pi)
    assert running.force == pytest.approx(push.force) and running.impulse == pytest.approx(4.0)
    ended = true_estimate(push, 3.0)
    assert ended.force == 0.0 and ended.impulse == pytest.approx(
        8.0) and ended.elapsed == pytest.approx(2.0)
    constant = true_estimate(Push(PushKind.CONSTANT, 30.0, 1.4, start=1.0), 5.0)
    assert constant.kind is PushKind.CONSTANT and constant.force == 30.0
    assert constant.impulse == pytest.approx(120.0)


@pytest.mark.parametrize('kind, size', [(PushKind.IMPULSE, 12.0), (PushKind.IMPULSE, 3.0),
                                        (PushKind.CONSTANT, 40.0)])
def test_oracle_is_the_table_lookup_for_the_true_push_from_its_start(
        bench: Bench, kind: PushKind, size: float) -> None:
    """
    Before the period the push starts in.

    The no-push gains; from it, for the rest of the run, the gains the table gives for the push
    itself (the rollout benchmark's 'scheduled'), a 30 N impulse within the running gate too.
    """
    push = Push(kind, size, bench.head, 0.0, start=PUSH_START)
    period = bench.robot.spec.control_period
    oracle = Oracle(
        suite_scheduler(bench.robot, bench.tables[PushKind.IMPULSE],
                        bench.tables[PushKind.CONSTANT]), push)
    rest = oracle.rest()
    found = bench.tables[kind].lookup(size, bench.head, 0.0)
    assert not np.allclose(rest.gains, found.gains)
    stamps = PUSH_START + period * np.arange(-5, 400)
    schedules = [oracle.schedule(true_estimate(push, t))
                 for t in stamps]  # the estimate's content is ignored
    for stamp, schedule in zip(stamps, schedules):
        expected = (found.gains,
                    found.desired) if stamp >= PUSH_START - period - 1e-9 else (rest.gains,
                                                                                rest.desired)
        assert np.array_equal(schedule.gains, expected[0]) and np.array_equal(
            schedule.desired, expected[1]), stamp


def test_fixed_lqr_holds_a_small_push_and_not_a_large_one(bench: Bench) -> None:
    """
    The fixed upright LQR in the suite's simulator.

    A 3 N·s head impulse is recovered by both criteria, a 20 N·s one is not; its gains never
    change.
    """
    policy = bench.fixed_lqr
    assert policy.schedule(true_estimate(Push(PushKind.IMPULSE, 20.0, bench.head, start=0.0),
                                         0.5)) is policy.rest()
    assert closed_loop_verdict(bench, 'lqr_upright', Push(PushKind.IMPULSE, 3.0, bench.head)) == {
        'paper': True, 'physical': True}
    assert closed_loop_verdict(bench, 'lqr_upright', Push(PushKind.IMPULSE, 20.0, bench.head)) == {
        'paper': False, 'physical': False}


def test_fixed_upright_lqr_is_what_the_lqr_tables_hold(bench: Bench) -> None:
    """
    FixedGains.upright_lqr is the schedule the upright LQR tables give any push.

    The same K, x_d upright and u_d the upright efforts.
    """
    lqr = FixedGains.upright_lqr(bench.robot).rest()
    table = upright_lqr_tables(bench.robot)[PushKind.CONSTANT].lookup(35.0, bench.head, math.pi)
    assert np.allclose(lqr.gains, table.gains, rtol=1e-12, atol=0)
    assert np.allclose(lqr.efforts, table.u_desired, rtol=0, atol=1e-12)
    assert not np.any(lqr.desired) and np.all(
        np.abs(lqr.gains[:, :bench.robot.nu].diagonal()) > 1.0)


def test_oracle_in_the_closed_loop_matches_the_rollout_scheduled(bench: Bench) -> None:
    """
    The oracle in the closed loop matches the rollout's scheduled controller.

    At nominal, the oracle scheduled in the suite's simulator recovers roughly what the fixed-base
    rollout's scheduled controller does (impulse forward, within two coarse steps), and more than
    the fixed upright LQR in the same simulator.
    """
    step = COARSE[PushKind.IMPULSE]
    oracle = closed_loop_limits(bench, 'impulse_forward', 'scheduled', resolution=COARSE)
    rollout = case_limits(bench, 'impulse_forward', 'scheduled')
    for criterion, value in oracle.items():
        assert value == pytest.approx(rollout[criterion],
                                      abs=2 * step), (criterion, oracle, rollout)
    lqr = closed_loop_limits(bench, 'impulse_forward', 'lqr_upright', resolution=COARSE,
                             criteria=('physical', ))
    assert oracle['physical'] > lqr['physical']


def test_unknown_closed_loop_controller_is_refused(bench: Bench) -> None:
    with pytest.raises(ValueError, match="'lqr_equilibrium'"):
        closed_loop_verdict(bench, 'lqr_equilibrium', Push(PushKind.IMPULSE, 1.0, bench.head))


# ---- the sweep

def test_mass_error_sweep_on_a_tiny_grid(bench: Bench, tmp_path: Path) -> None:
    """
    Two mass errors, one case, one controller.

    Each limit closes its bracket on its own robot (it recovers, one step more does not), and the
    figure draws it.
    """
    ticks = []
    errors = (-0.1, 0.1)
    sweep = mass_error_sweep(bench, errors, ('impulse_forward', ), ('lqr_upright', ),
                             resolution=COARSEST, progress=lambda: ticks.append(1))
    assert len(ticks) == 2 and sweep['errors'] == list(errors) and sweep['criterion'] == 'physical'
    assert sweep['profile'] == 'nominal' and sweep['resolution'] == {
        'impulse': 5.0, 'constant': 25.0
    }
    limits = sweep['limits']['impulse_forward']['lqr_upright']
    assert len(limits) == 2
    for error, limit in zip(errors, limits):
        profile = with_mass_error(NOMINAL, error)
        assert limit > 0
        assert closed_loop_verdict(bench, 'lqr_upright', Push(PushKind.IMPULSE, limit, bench.head),
                                   profile)['physical']
        assert not closed_loop_verdict(bench, 'lqr_upright',
                                       Push(PushKind.IMPULSE, limit + 5.0, bench.head),
                                       profile)['physical']
    path = report._save(report.mass_sweep_figure(sweep), tmp_path / 'sweep.png')
    assert path.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'


def test_mass_error_sweep_refuses_bad_input(bench: Bench) -> None:
    """A mass error beyond ±10 % or an unknown case fails before any run."""
    with pytest.raises(ConfigError, match=r'mass_error: 0.2 must be'):
        mass_error_sweep(bench, (0.0, 0.2))
    with pytest.raises(ValueError, match='impulse_sideways'):
        mass_error_sweep(bench, (0.0,), ('impulse_sideways',))


# ---- the command lines

def test_benchmark_jobs_count_every_progress_call() -> None:
    assert benchmark_jobs(4, None) == 16
    assert benchmark_jobs(1, NOMINAL) == 4 + len(CLOSED_LOOP) - 1 + len(CLOSED_LOOP)
    assert SUITE in CLOSED_LOOP


def test_recovery_profile_of_unknown_name_fails_naming_it(capsys: pytest.CaptureFixture) -> None:
    cli = benchmark_script('recovery')
    assert cli.main(['--profile', 'realistik']) == 2
    err = capsys.readouterr().err
    assert "unknown robot profile 'realistik'" in err and 'nominal, realistic' in err
    assert cli.main(['--model', 'lateral', '--profile', 'realistic']) == 2
    assert '--profile is for the sagittal model' in capsys.readouterr().err


def test_recovery_formats_the_closed_loop_table_side_by_side() -> None:
    """Each controller's cell is its nominal figure, then its figure on the profile's robot."""
    cli = benchmark_script('recovery')
    limits = {
        SUITE: {'paper': 11.2, 'physical': 9.7}, 'lqr_upright': {'paper': 10.0, 'physical': 10.0},
        'scheduled': {'paper': 13.0, 'physical': 12.5}
    }
    profiled = {c: {k: v - 1.0 for k, v in by.items()} for c, by in limits.items()}
    text = cli.format_closed_loop({'profile': 'realistic', 'nominal': {'impulse_forward': limits},
                                   'profiled': {'impulse_forward': profiled}}, cli.benchmark)
    lines = text.splitlines()
    assert 'nominal / realistic' in lines[0] and lines[1].split()[2:] == list(CLOSED_LOOP)
    row = lines[3].split()
    assert row[:2] == ['impulse_forward', 'N·s']
    assert row[2:5] == ['10.0', '/', '9.0'] and row[-3:] == ['9.7', '/', '8.7']


def test_loop_benchmark_runs_on_each_models_tables(capsys: pytest.CaptureFixture) -> None:
    """
    The loop benchmark's realistic runs take a model's delay tables where it has them.

    Else its own; an unknown model is refused naming its file.
    """
    cli = benchmark_script('loop')
    delay, label = cli.realistic_tables('sagittal')
    assert label == 'its actuation-delay tables'
    assert {path.name for path in delay.values()} == {
        f'sagittal_delay1_{kind.value}.json' for kind in PushKind}
    shipped, label = cli.realistic_tables('3d')
    assert 'none made for the delay' in label
    assert {path.name for path in shipped.values()} == {
        f'3d_{kind.value}.json' for kind in PushKind}
    assert cli.main(['--model', 'nope', '--estimator-only']) == 2
    assert 'nope.yaml' in capsys.readouterr().err


def test_loop_benchmark_prints_an_estimator_only_result(capsys: pytest.CaptureFixture) -> None:
    """
    Without the loop runs only the estimator table prints.

    Direction errors split at 20 N, the detection bound beside the delay.
    """
    cli = benchmark_script('loop')
    row = {'constant_size_error_pct': 1.5, 'impulse_error_pct': 2.5, 'height_error_m': 0.08,
           'direction_error_deg': 18.5, 'direction_error_deg_small': 1.0,
           'detection_delay_ms': 41.0, 'detection_bound_ms': 26.6, 'pushes': 5, 'fell': False}
    cli.print_table({'model': '3d', 'estimator': {'3d_mixed_sequence': row},
                     'estimator_realistic': {}, 'realistic_tables': 'its tables'})
    out = capsys.readouterr().out
    assert 'round trip' not in out and out.startswith('model: 3d')
    line = next(line for line in out.splitlines() if line.startswith('3d_mixed_sequence'))
    assert line.split() == ['3d_mixed_sequence', '5', '1.50', '2.50', '0.0800', '18.50', '1.00',
                            '41.0', '26.6', 'False']


def test_loop_benchmark_bounds_each_push_by_its_own_force_and_length() -> None:
    """
    The estimator row's bound is the longest of its pushes' bounds.

    A constant 10 N push (unending) and a 3 N·s impulse (30 N for 0.1 s), under the realistic
    profile's sensors; 0 with exact readings.
    """
    cli = benchmark_script('loop')
    episodes = [PushEpisode(1.0, 5.0, False, 10.0, 1.49, 10.0, 1.49, 0.05, 0.0, 0.0),
                PushEpisode(7.0, 7.1, True, 3.0, 1.49, 3.0, 1.49, 0.03, math.pi, math.pi)]
    summary = RunSummary(8.0, False, '', {}, {}, episodes, {}, [])
    model = load_robot(model_file('sagittal'))
    bound = DetectionBound(model, estimator_settings('sagittal', cli.REALISTIC))
    expected = max(bound.earliest_detection(10.0 * direction_vector(0.0)),
                   bound.earliest_detection(30.0 * direction_vector(math.pi), 0.1))
    row = cli.estimator_accuracy(summary, bound)
    assert row['detection_bound_ms'] == pytest.approx(1000 * expected)
    assert 20 < row['detection_bound_ms'] < row['detection_delay_ms'] == pytest.approx(50)
    exact = DetectionBound(model, estimator_settings('sagittal', None))
    assert cli.estimator_accuracy(summary, exact)['detection_bound_ms'] == 0.0


def test_report_mass_sweep_options_are_checked(tmp_path: Path,
                                               capsys: pytest.CaptureFixture) -> None:
    """
    An unknown base profile, a mass error beyond ±10 %.

    --profile without --mass-sweep and the lateral model are refused with exit code 2, naming what
    is wrong.
    """
    config = str(REPO / 'config' / 'optimize_sagittal.yaml')
    out = str(tmp_path / 'figures')
    assert report.main(
        ['--config', config, '--output-dir', out, '--mass-sweep', '--profile', 'nope']) == 2
    assert "unknown robot profile 'nope'" in capsys.readouterr().err
    assert report.main(
        ['--config', config, '--output-dir', out, '--mass-sweep', '--mass-errors', '0', '20']) == 2
    assert 'mass_error: 0.2 must be' in capsys.readouterr().err
    assert report.main(['--config', config, '--output-dir', out, '--profile', 'realistic']) == 2
    assert '--profile is an option of --mass-sweep' in capsys.readouterr().err
    assert report.main(['--model', 'lateral', '--mass-sweep']) == 2
    assert '--mass-sweep is for the sagittal model' in capsys.readouterr().err


def test_noisy_readings_run_the_chain_on_the_noisy_running_gate(bench: Bench) -> None:
    """
    Under noisy joint readings the scheduler runs on the model's gate for them, offline and DDS.

    The rule for noisy readings sets no running gate (their filtered force rises over 40-50 ms,
    so a strong impulse would run on constant gains meanwhile) and keeps a held impulse's gains
    NOISY_IMPULSE_HOLD; then the model's tuning file sets the gate it measured for them (30 N,
    config/tuning/sagittal.yaml).  Exact readings keep the model's own gate and hold; the demo
    sets the scheduler node as the offline chain sets its scheduler.
    """
    cli = benchmark_script('loop')
    realistic = load_profile(cli.REALISTIC)
    tuned = node_settings(SchedulerSettings, 'gain_scheduler', bench.robot,
                          str(bench.robot.spec.path))
    assert tuned.running_constant_force and min(tuned.running_constant_force) > 0
    assert scheduler_sensor_settings(tuned, NOMINAL) is tuned
    ruled = replace(tuned, running_constant_force=(), impulse_hold=NOISY_IMPULSE_HOLD)
    assert NOISY_IMPULSE_HOLD < tuned.impulse_hold
    assert scheduler_sensor_settings(tuned, realistic) == ruled
    assert scheduler_sensor_settings(tuned, replace(NOMINAL, velocity_noise_revolute=0.01)
                                     ) == ruled
    gate = model_tuning(bench.robot, noisy=True)['gain_scheduler']['running_constant_force']
    assert 0 < max(gate) < min(tuned.running_constant_force)
    policy = closed_loop_policy(bench, SUITE, Push(PushKind.CONSTANT, 10.0, bench.head),
                                realistic)
    assert policy.settings == replace(ruled, running_constant_force=gate)
    assert closed_loop_policy(bench, SUITE, Push(PushKind.CONSTANT, 10.0, bench.head)
                              ).settings == tuned
    assert sensor_parameters('sagittal', cli.REALISTIC)['gain_scheduler'] == {
        'running_constant_force': gate, 'impulse_hold': NOISY_IMPULSE_HOLD}
    assert sensor_parameters('sagittal', None) == {'push_estimator': {}, 'gain_scheduler': {}}
