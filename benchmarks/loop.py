"""
Closed-loop benchmark of the node suite over DDS, beside a bare rclpy baseline of the same run.

Prints (or with --json gives as one object):
  * ``baseline``: a bare rclpy round trip between two processes, the same message types
    (/joint_states out, a Float64MultiArray back), QoS and rate, p50 / p99, at 100 Hz and 1 kHz;
  * ``suite_100hz``, ``suite_1khz``: the full lockstep suite (one hop: each joint state is
    commanded with the schedule of the previous one), latency from a /joint_states message to
    its effort command (measured by the simulator), p50 / p99, each also as a ratio to the
    baseline p99, and the lockstep real-time factor (sim time over wall time);
  * ``controller_only_*``: the same with the torque controller alone (startup gains);
  * ``suite_1khz_single_threaded``, ``suite_1khz_container``,
    ``suite_1khz_container_without_simulator``:
    the 1 kHz suite again, its nodes on rclpy's SingleThreadedExecutor (the default is the
    EventsExecutor), all in the one ``suite`` process, and all but the simulator in it; every
    row has each process's CPU milliseconds per period (``cpu_ms_per_period``), the node-by-node
    comparison of the executors;
  * ``realtime_1khz``: 60 s in real-time mode at 1 kHz (simulator against wall time, controller
    commanding every joint state at once): periods, late periods (no command by the next
    period boundary), latency p99;
  * ``estimator``: the estimator's accuracy on the model's shipped push bags (the sagittal
    model's three, another model's demo bag) on its optimised tables, and ``estimator_realistic``
    the same under config/profiles/realistic.yaml (the estimator set for its sensors; the
    sagittal model on the tables made for its actuation delay, gain_tables/sagittal_delay1_*,
    another model on its own tables, there being none made for the delay); beside the worst
    detection delay, the longest of the pushes' detection bounds (the soonest any detector on the
    estimator's readings could see each: core/estimation/detectability.py).

    python benchmarks/loop.py [--json] [--quick] [--model sagittal|lateral|3d] [--estimator-only]

The loop runs replay the model's demo bag; --estimator-only skips them and the baseline.

Targets: lockstep real-time factor >= 1 at 1 kHz, suite p99 <= 2 x the baseline p99 at 1 kHz,
at most 0.1 % late periods in real time at 1 kHz; estimator: size error < 5 %, height error
< 5 cm, direction error < 5 degrees for pushes above 20 N, detection within 20 ms.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
import subprocess
import sys
import tempfile
import time

from balance_ros.core.errors import BalanceError
from balance_ros.core.estimation.detectability import DetectionBound
from balance_ros.core.io.run_analysis import RunSummary
from balance_ros.core.model.contact_robot import load_robot
from balance_ros.core.model.push import direction_vector, PushKind
from balance_ros.nodes.signals import STACK_SIGNAL
from balance_ros.nodes.suite import DEFAULT_NODES
from balance_ros.tools.demo import (
    DEFAULT_MODEL, demo_bag, estimator_settings, model_file, REPO, run_scenario, scenario_bags,
    shipped_tables,
)

TARGETS = {
    'real_time_factor_1khz': 1.0, 'suite_p99_over_baseline_p99_1khz': 2.0, 'late_period_fraction':
    0.001, 'constant_size_error_pct': 5.0, 'height_error_m': 0.05, 'impulse_error_pct': 5.0,
    'direction_error_deg': 5.0, 'detection_delay_ms': 20.0
}
DIRECTION_FORCE = 20.0
"""The direction target holds for pushes above this mean force (N); smaller ones are reported
apart (``direction_error_deg_small``)."""
RATES = {'100hz': 0.01, '1khz': 0.001}
REALISTIC = REPO / 'config' / 'profiles' / 'realistic.yaml'
DELAY_TABLES = 'gain_tables/{model}_delay1_{kind}.json'
"""The tables optimised for the realistic profile's one period of actuation delay, where a model
has them (the sagittal model)."""
HOSTING = {
    'single_threaded': {'executor': 'single'}, 'container': {'container': DEFAULT_NODES},
    'container_without_simulator':
    {'container': tuple(n for n in DEFAULT_NODES if n != 'simulator')}
}
"""The 1 kHz suite's other ways of running: each node on the SingleThreadedExecutor, all in one
process, all but the simulator (the robot's stand-in) in one process."""
REALTIME_SECONDS = 60.0
ROUNDTRIP_SECONDS = 5.0
WARMUP_SECONDS = 1.0
ECHO_EXIT_TIMEOUT = 10.0
"""Round trips not counted at the start of the baseline (matching of reliable endpoints)."""


def _worst(values: list[float]) -> float:
    finite = [v for v in values if not math.isnan(v)]
    return max(finite) if finite else math.nan


def estimator_accuracy(summary: RunSummary, bound: DetectionBound) -> dict[str, float]:
    """
    Worst errors of the estimator over a run's pushes.

    Beside them the longest of the pushes' detection bounds (``detectability``: the soonest any
    detector on the estimator's readings could see each).
    """
    constant = [e for e in summary.episodes if not e.impulsive]
    impulses = [e for e in summary.episodes if e.impulsive]
    return {
        'constant_size_error_pct': 100 * _worst([e.size_error for e in constant]),
        'impulse_error_pct': 100 * _worst([e.size_error for e in impulses]),
        'height_error_m': _worst([e.height_error for e in summary.episodes]),
        'direction_error_deg': math.degrees(_worst([
            e.direction_error for e in summary.episodes if e.force > DIRECTION_FORCE])),
        'direction_error_deg_small': math.degrees(_worst([
            e.direction_error for e in summary.episodes if e.force <= DIRECTION_FORCE])),
        'detection_delay_ms': 1000 * _worst([e.detection_delay for e in summary.episodes]),
        'detection_bound_ms': 1000 * _worst([
            bound.earliest_detection(e.force * direction_vector(e.true_direction),
                                     e.end - e.start if e.impulsive else math.inf)
            for e in summary.episodes]),
        'pushes': len(summary.episodes),
        'fell': summary.fell,
    }


def loop_figures(summary: RunSummary) -> dict[str, float]:
    """Latency and real-time factor from the simulator's loop statistics."""
    keys = ('latency_p50_ms', 'latency_p99_ms', 'latency_max_ms', 'real_time_factor')
    return {k: summary.loop.get(k, math.nan) for k in keys}


def roundtrip(period: float, seconds: float, joints: int = 2) -> dict[str, float]:
    """
    Bare rclpy round trip: this process publishes a JointState every ``period`` s.

    And times the Float64MultiArray an echo process answers with (suite QoS), p50 / p99 in ms over
    ``seconds`` after WARMUP_SECONDS.
    """
    import numpy as np
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    from balance_ros.nodes.common import RELIABLE, use_dds_profile
    from balance_ros.tools.domain import isolate

    isolate()
    use_dds_profile()  # the suite's DDS profile, inherited by the echo process
    echo = subprocess.Popen([sys.executable, __file__, '--echo'])
    rclpy.init()
    node = rclpy.create_node('roundtrip_robot')
    sent: dict[int, float] = {}
    latencies: list[float] = []

    def on_reply(msg: Float64MultiArray) -> None:
        started = sent.pop(int(msg.data[0]), None)
        if started is not None:
            latencies.append(time.perf_counter() - started)

    publisher = node.create_publisher(JointState, '/joint_states', RELIABLE)
    node.create_subscription(Float64MultiArray, '/effort_controller/commands', on_reply, RELIABLE)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    try:
        deadline = time.monotonic() + 60.0
        while publisher.get_subscription_count() < 1 or node.count_publishers(
                '/effort_controller/commands') < 1:
            executor.spin_once(timeout_sec=0.05)
            if time.monotonic() > deadline:
                raise RuntimeError('the echo process did not connect')
        names = [f'joint_{i}' for i in range(joints)]
        warmup = int(WARMUP_SECONDS / period)
        count = warmup + int(seconds / period)
        next_send = time.perf_counter()
        for k in range(count):
            if k == warmup:  # discovery and first-sample effects are over: start counting
                latencies.clear()
            msg = JointState(name=names, position=[float(k)] * joints, velocity=[0.0] * joints,
                             effort=[0.0] * joints)
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(k * round(period * 1e9),
                                                                    1_000_000_000)
            sent[k] = time.perf_counter()
            publisher.publish(msg)
            next_send += period
            while time.perf_counter() < next_send:
                executor.spin_once(timeout_sec=max(0.0, next_send - time.perf_counter()))
        end = time.perf_counter() + 0.5
        while sent and time.perf_counter() < end:
            executor.spin_once(timeout_sec=0.01)
    finally:
        node.destroy_node()
        rclpy.shutdown()
        _stop(echo)
    values = np.array(latencies) * 1e3
    return {'p50_ms': float(np.percentile(values, 50)), 'p99_ms': float(np.percentile(values, 99)),
            'samples': int(values.size), 'lost': int(len(sent))}


def echo() -> None:
    """
    Run the baseline's other process.

    It answers every JointState with a Float64MultiArray (its first position).
    """
    from balance_ros.nodes.signals import ShutdownOnSignal
    shutdown = ShutdownOnSignal.install()  # the nodes' own SIGTERM handling, before rclpy loads

    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.signals import SignalHandlerOptions
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    from balance_ros.nodes.common import RELIABLE

    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node('roundtrip_controller')
    publisher = node.create_publisher(Float64MultiArray, '/effort_controller/commands', RELIABLE)
    node.create_subscription(
        JointState, '/joint_states',
        lambda msg: publisher.publish(Float64MultiArray(data=[msg.position[0], 0.0])), RELIABLE)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    while not shutdown.requested.is_set():
        executor.spin_once(timeout_sec=0.05)
    executor.shutdown()
    node.destroy_node()
    rclpy.shutdown()
    shutdown.ignore_further()


def _stop(echo: subprocess.Popen) -> None:
    """
    Terminate the echo process.

    One that does not exit within ECHO_EXIT_TIMEOUT s is asked for its stacks (stderr), killed,
    and reported.
    """
    echo.terminate()
    try:
        echo.wait(timeout=ECHO_EXIT_TIMEOUT)
    except subprocess.TimeoutExpired:
        echo.send_signal(STACK_SIGNAL)
        time.sleep(1.0)
        echo.kill()
        echo.wait()
        print(f'the echo process did not exit within {ECHO_EXIT_TIMEOUT} s of SIGTERM; killed '
              '(its stacks are above)', file=sys.stderr)


def realistic_tables(model: str) -> tuple[dict[PushKind, Path], str]:
    """Return the tables a model runs on under the realistic profile, and what they are."""
    delay = {kind: REPO / DELAY_TABLES.format(model=model, kind=kind.value) for kind in PushKind}
    if all(path.is_file() for path in delay.values()):
        return delay, 'its actuation-delay tables'
    return shipped_tables(load_robot(model_file(model))), 'its tables (none made for the delay)'


def run(quick: bool, workdir: Path, model: str = DEFAULT_MODEL,
        estimator_only: bool = False) -> dict[str, object]:
    """Every measurement of a model (the loop runs replay its demo bag); returns the result."""
    result: dict[str, object] = {'model': model, 'baseline': {}, 'estimator': {},
                                 'estimator_realistic': {}}
    if not estimator_only:
        result |= loop_runs(workdir, model)
    tables, result['realistic_tables'] = realistic_tables(model)
    robot = load_robot(model_file(model))
    bounds = {profile: DetectionBound(robot, estimator_settings(model, profile))
              for profile in (None, REALISTIC)}
    for bag in [demo_bag(model)] if quick else scenario_bags(model):
        print(f'estimator run: {bag.name}', file=sys.stderr)
        _, summary, problems = run_scenario(bag, workdir / bag.name, tail=3.0, timeout=900.0,
                                            model=model)
        result['estimator'][bag.name] = {**estimator_accuracy(summary, bounds[None]),
                                         'problems': problems}
        print(f'estimator run under the realistic profile: {bag.name}', file=sys.stderr)
        _, summary, problems = run_scenario(bag, workdir / f'{bag.name}_realistic', tail=3.0,
                                            timeout=900.0, model=model, tables=tables,
                                            profile=REALISTIC)
        result['estimator_realistic'][bag.name] = {
            **estimator_accuracy(summary, bounds[REALISTIC]), 'problems': problems}
    result['targets'] = TARGETS
    return result


def loop_runs(workdir: Path, model: str) -> dict[str, object]:
    """Measure the baseline round trips and the latency and real-time runs of a model's suite."""
    result: dict[str, object] = {'baseline': {}}
    for name, period in RATES.items():
        print(f'baseline round trip: {name}', file=sys.stderr)
        result['baseline'][f'roundtrip_{name}'] = roundtrip(period, ROUNDTRIP_SECONDS)
    latency_bag = demo_bag(model)
    runs = [(f"{'suite' if scheduled else 'controller_only'}_{name}", period,
             {'scheduled': scheduled}) for name, period in RATES.items()
            for scheduled in (True, False)]
    runs += [(f'suite_1khz_{label}', RATES['1khz'], hosting) for label, hosting in HOSTING.items()]
    for label, period, options in runs:
        print(f'latency run: {label}', file=sys.stderr)
        cpu: dict[str, float] = {}
        _, summary, problems = run_scenario(latency_bag, workdir / label, tail=0.5, timeout=900.0,
                                            common={'control_period': period}, cpu=cpu,
                                            model=model, **options)
        figures = loop_figures(summary)
        baseline = result['baseline'][
            f"roundtrip_{'1khz' if period == RATES['1khz'] else '100hz'}"]['p99_ms']
        periods = summary.loop.get('periods', math.nan)
        result[label] = {
            **figures, 'p99_over_baseline_p99': figures['latency_p99_ms'] / baseline,
            'cpu_ms_per_period': {node: 1e3 * seconds / periods
                                  for node, seconds in cpu.items()}, 'problems': problems
        }
    print('real-time run: 60 s at 1 kHz', file=sys.stderr)
    bag_seconds = _bag_seconds(latency_bag)
    _, summary, problems = run_scenario(latency_bag, workdir / 'realtime_1khz',
                                        tail=max(0.5, REALTIME_SECONDS - bag_seconds),
                                        timeout=900.0, common={'control_period':
                                                               RATES['1khz']}, mode='realtime',
                                        model=model)
    loop = summary.loop
    result['realtime_1khz'] = {
        'periods': loop.get('periods', math.nan), 'late_periods':
        loop.get('late_periods', math.nan), 'latency_p99_ms': loop.get('latency_p99_ms', math.nan),
        'fell': summary.fell, 'problems': problems
    }
    return result


def _bag_seconds(bag: Path) -> float:
    """Sim seconds from the first to the last push request of a bag."""
    from balance_ros.core.io.recording import load_push_schedule
    requests = load_push_schedule(bag)
    return (requests[-1].stamp_ns - requests[0].stamp_ns) * 1e-9


def print_table(result: dict[str, object]) -> None:
    """Readable tables of the result."""
    print(f"model: {result['model']}")
    if 'realtime_1khz' in result:
        print_loop_tables(result)
    print(f"\n{'estimator':<26}{'pushes':>7}{'const %':>9}{'impulse %':>10}{'height m':>10}"
          f"{'dir deg':>9}{'(<=20 N)':>9}{'delay ms':>9}{'bound ms':>9}  fell")
    for section, suffix in (('estimator', ''), ('estimator_realistic', ' (R)')):
        for bag, row in result[section].items():
            print(
                f"{bag + suffix:<26}{row['pushes']:7d}{row['constant_size_error_pct']:9.2f}"
                f"{row['impulse_error_pct']:10.2f}{row['height_error_m']:10.4f}"
                f"{row['direction_error_deg']:9.2f}{row['direction_error_deg_small']:9.2f}"
                f"{row['detection_delay_ms']:9.1f}{row['detection_bound_ms']:9.1f}  "
                f"{row['fell']}")
    print('(R): under config/profiles/realistic.yaml, the estimator set for its sensors, '
          f"{result['realistic_tables']}")
    print("bound: the longest of the pushes' detection bounds, the soonest any detector on the "
          "estimator's readings could see each (core/estimation/detectability.py)")
    print('\ntargets: ' + ', '.join(f'{k} {v}' for k, v in TARGETS.items()))


def print_loop_tables(result: dict[str, object]) -> None:
    """Print the baseline, latency and real-time tables."""
    print(f"\n{'round trip':<26}{'p50 ms':>9}{'p99 ms':>9}")
    for label, row in result['baseline'].items():
        print(f"{label:<26}{row['p50_ms']:9.2f}{row['p99_ms']:9.2f}")
    print(
        f"\n{'loop':<30}{'p50 ms':>9}{'p99 ms':>9}{'max ms':>9}{'p99/base':>9}{'RTF':>7}  CPU ms "
        'per period'
    )
    labels = [f'{who}_{rate}' for rate in RATES for who in ('suite', 'controller_only')]
    for label in labels + [f'suite_1khz_{hosting}' for hosting in HOSTING]:
        row = result[label]
        cpu = row['cpu_ms_per_period']
        print(
            f"{label:<30}{row['latency_p50_ms']:9.2f}{row['latency_p99_ms']:9.2f}"
            f"{row['latency_max_ms']:9.2f}{row['p99_over_baseline_p99']:9.2f}"
            f"{row['real_time_factor']:7.2f}  total {sum(cpu.values()):.2f}: "
            + ', '.join(f'{node} {ms:.2f}' for node, ms in cpu.items()))
    rt = result['realtime_1khz']
    print(
        f"\nrealtime_1khz: {rt['periods']:.0f} periods, {rt['late_periods']:.0f} late, p99 "
        f"{rt['latency_p99_ms']:.2f} ms"
    )


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point."""
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument('--json', action='store_true',
                        help='print one JSON object instead of tables')
    parser.add_argument('--quick', action='store_true',
                        help="estimator accuracy on the model's demo bag only")
    parser.add_argument('--model', default=DEFAULT_MODEL,
                        help='model: config/models/<model>.yaml (default %(default)s; also '
                        'lateral, 3d)')
    parser.add_argument('--estimator-only', action='store_true',
                        help='only the estimator runs (no baseline, latency or real-time runs)')
    parser.add_argument('--echo', action='store_true',
                        help=argparse.SUPPRESS)  # the baseline's echo process
    args = parser.parse_args(argv)
    if args.echo:
        echo()
        return 0
    with tempfile.TemporaryDirectory(prefix='balance_loop_') as workdir:
        try:
            result = run(args.quick, Path(workdir), args.model, args.estimator_only)
        except BalanceError as exc:
            print(f'loop: {exc}', file=sys.stderr)
            return 2
    if args.json:
        print(json.dumps(result, default=float))
    else:
        print_table(result)
    return 0


if __name__ == '__main__':
    sys.exit(main())
