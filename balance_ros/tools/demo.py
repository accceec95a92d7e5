"""
The main job (`make demo`): the whole node suite over DDS on a recorded push scenario.

Starts every node as its own process on a private ROS domain with localhost discovery,
records the run, replays a push bag in lockstep, stops everything cleanly, and prints a
summary (recovered or fell, peaks, estimator error against the ground truth, feet that left the
ground, loop latency) plus a plot of the push chain's joints (the sagittal ankle and hip; the
lateral left leg and torso, like the paper's Figs. 7 and 8), the efforts and estimated vs true
push.  ``--model`` picks the model (config/models/<model>.yaml, its parameter file
config/<model>.yaml and, by default, the demo scenario of its scenario file); ``--lqr`` runs the
suite on the upright LQR as its only table.  Exits non-zero if anything failed.
"""

from __future__ import annotations

import argparse
from collections.abc import Collection
from dataclasses import dataclass, field, fields
import math
import os
from pathlib import Path
import signal
import subprocess
import sys
import time

from balance_ros.core.control.lqr_tables import upright_lqr_tables
from balance_ros.core.dynamics.profile import load_profile, NOMINAL, RobotProfile
from balance_ros.core.errors import BalanceError, ConfigError
from balance_ros.core.estimation.observer import EstimatorSettings
from balance_ros.core.io import interfaces
from balance_ros.core.io.recording import load_scenarios, scenario_header
from balance_ros.core.io.run_analysis import read_run, RunRecord, RunSummary, summarize
from balance_ros.core.model.contact_robot import ContactRobot, load_robot
from balance_ros.core.model.push import PushKind
from balance_ros.core.parameters import (
    NODE_SETTINGS, node_settings, sensor_node_settings, SENSOR_RULES, table_path,
)
from balance_ros.nodes.common import (
    EXECUTOR_VARIABLE, MATCHED_PUBLISHERS, MATCHED_SUBSCRIBERS, RELIABLE,
)
from balance_ros.nodes.signals import STACK_SIGNAL
from balance_ros.tools.domain import isolate
from balance_ros.tools.make_bags import SCENARIO_FILES
from diagnostic_msgs.msg import DiagnosticArray
import numpy as np
import yaml

REPO = Path(__file__).resolve().parents[2]
DEFAULT_MODEL = 'sagittal'
OPTIMIZE_COMMAND = 'balance-optimize config/optimize_{model}.yaml'
STARTUP_TIMEOUT = 60.0
"""Wall seconds the nodes have to come up and match before the simulator starts (the player waits
as long for its subscribers before reporting it)."""
SETTLE_TIME = 0.5
"""Wall seconds the nodes are left, once the simulator has stopped, before the rest are stopped:
ten of Fast DDS's 50 ms heartbeats (config/dds/fastdds.xml), after which a lost sample is
repaired."""


def model_file(model: str) -> Path:
    """Return a model's model file."""
    return REPO / 'config' / 'models' / f'{model}.yaml'


def demo_bag(model: str) -> Path:
    """Return the bag of the demo scenario of a model's scenario file."""
    for path in sorted(REPO.glob(SCENARIO_FILES)):
        model_path, demo = scenario_header(path)
        if model_path == model_file(model).resolve() and demo:
            return REPO / 'bags' / demo
    raise ConfigError(
        f'no scenario file {SCENARIO_FILES} of model {model!r} names a demo scenario')


def scenario_bags(model: str) -> list[Path]:
    """Return the bags of every scenario of a model's scenario files, in file order."""
    bags = [REPO / 'bags' / scenario.name for path in sorted(REPO.glob(SCENARIO_FILES))
            if scenario_header(path)[0] == model_file(model).resolve()
            for scenario in load_scenarios(path)]
    if not bags:
        raise ConfigError(f'no scenario file {SCENARIO_FILES} is of model {model!r}')
    return bags


def lqr_tables(robot: ContactRobot, directory: Path) -> dict[PushKind, Path]:
    """Write the upright-LQR tables of a robot (core.control.lqr_tables) and return their paths."""
    directory.mkdir(parents=True, exist_ok=True)
    paths = {}
    for kind, table in upright_lqr_tables(robot).items():
        paths[kind] = directory / f'{robot.name}_{kind.value}_upright_lqr.json'
        table.save(paths[kind])
    return paths


def shipped_tables(robot: ContactRobot) -> dict[PushKind, Path]:
    """
    Return a model's optimised tables.

    ConfigError naming a missing one and the command that makes it.
    """
    paths = {kind: REPO / table_path(robot.name, kind) for kind in PushKind}
    for path in paths.values():
        if not path.is_file():
            raise ConfigError(
                f'gain table {path.relative_to(REPO)} is missing: make it with '
                f'`{OPTIMIZE_COMMAND.format(model=robot.name)}`, or run the demo with --lqr '
                '(the upright LQR as the only table)')
    return paths


@dataclass
class Suite:
    """The node processes of one run, started in order and stopped in reverse."""

    env: dict[str, str]
    log_dir: Path
    params_file: Path
    common: dict[str, object] = field(default_factory=dict)
    processes: dict[str, subprocess.Popen] = field(default_factory=dict)

    def start(self, name: str, hosted: dict[str, dict[str, object]] | None = None,
              **overrides: object) -> subprocess.Popen:
        """
        Start the node executable ``name`` (as its console script would).

        With the model's parameter file plus the run's common and per-node overrides; ``hosted``
        makes it the one-process ``suite`` of those nodes, each with its own overrides.

        Overrides go in a second parameter file under the node's own name: node-specific
        entries of the first file would otherwise win over ``-p`` (which applies to all nodes).
        """
        nodes = hosted if hosted is not None else {name: overrides}
        args = [sys.executable, '-m', 'balance_ros.nodes', name,
                *(['--nodes', *nodes] if hosted is not None else []),
                '--ros-args', '--params-file', str(self.params_file)]
        sections = {node: {'ros__parameters': {**self.common, **extra}}
                    for node, extra in nodes.items() if {**self.common, **extra}}
        if sections:
            path = self.log_dir / f'{name}.params.yaml'
            path.write_text(yaml.safe_dump(sections))
            args += ['--params-file', str(path)]
        log = open(self.log_dir / f'{name}.log', 'w')
        process = subprocess.Popen(args, env=self.env, stdout=log, stderr=subprocess.STDOUT,
                                   cwd=REPO)
        self.processes[name] = process
        return process

    def failed(self) -> list[str]:
        """Nodes that exited on their own with a non-zero status."""
        return [n for n, p in self.processes.items() if p.poll() not in (None, 0)]

    def cpu_seconds(self) -> dict[str, float]:
        """
        CPU seconds (user + system) each running process has used so far.

        (Linux /proc; empty elsewhere).
        """
        ticks = os.sysconf('SC_CLK_TCK') if hasattr(os, 'sysconf') else 100
        used = {}
        for name, process in self.processes.items():
            try:
                fields = Path(f'/proc/{process.pid}/stat').read_text().rpartition(')')[2].split()
            except OSError:
                continue
            used[name] = (int(fields[11]) + int(fields[12])) / ticks
        return used

    def stop(self, timeout: float = 30.0) -> dict[str, int]:
        """
        Stop the nodes in reverse start order, each once the one before has exited.

        SIGINT, then SIGKILL if it has not exited within ``timeout`` s; returns the exit codes.
        Once the simulator (the loop's source) has stopped, the rest are left SETTLE_TIME to take
        what is in flight, so the recorder, stopped last, gets every message while its writers
        are alive to repair a lost one.  A straggler is first asked for its threads' stacks
        (``signals.STACK_SIGNAL``), which go to its log.
        """
        codes = {}
        for name, process in reversed(list(self.processes.items())):
            if process.poll() is not None:
                codes[name] = process.returncode
                continue
            process.send_signal(signal.SIGINT)
            try:
                codes[name] = process.wait(timeout)
            except subprocess.TimeoutExpired:
                process.send_signal(STACK_SIGNAL)
                time.sleep(1.0)
                print(f'node {name} did not stop within {timeout:.0f} s of SIGINT: killed '
                      f'(the stacks of its threads are in {self.log_dir / name}.log)',
                      file=sys.stderr)
                process.kill()
                codes[name] = process.wait()
            if name == 'simulator':
                time.sleep(SETTLE_TIME)
        return codes


def unmatched(expected: dict[str, int], summaries: dict[str, dict[str, int]],
              nodes: Collection[str]) -> list[str]:
    """
    Return what keeps the nodes' endpoints from being matched on both sides (none: ready).

    ``summaries`` holds the newest matched-endpoint counts of each node's /diagnostics summary
    (:func:`nodes.common.matched_endpoints`); each of ``nodes`` must have sent one. Of each topic
    of ``expected`` (its subscribers) that a node writes, each writer must have matched that many
    readers and each reader as many writers as there are nodes writing it.
    """
    problems = [f'no /diagnostics summary from {name} yet' for name in nodes
                if name not in summaries]
    writers = {topic: sum(MATCHED_SUBSCRIBERS + topic in values for values in summaries.values())
               for topic in expected}
    for name, values in sorted(summaries.items()):
        for topic, count in expected.items():
            if not writers[topic]:
                continue  # its writer (the simulator, the player) starts later
            readers = values.get(MATCHED_SUBSCRIBERS + topic)
            if readers is not None and readers < count:
                problems.append(f'{name} writes {topic} to {readers} of {count} readers')
            matched = values.get(MATCHED_PUBLISHERS + topic)
            if matched is not None and matched < writers[topic]:
                problems.append(f'{name} reads {topic} from {matched} of {writers[topic]} writers')
    return problems


def wait_until_matched(expected: dict[str, int], nodes: Collection[str], timeout: float,
                       suite: Suite) -> None:
    """
    Block until the nodes are discovered and matched, before the simulator starts.

    Each topic of ``expected`` must have that many subscribers in the graph, and each of ``nodes``
    must report on /diagnostics that its endpoints are matched (:func:`unmatched`). Subscriber
    counts alone let the run begin before a publisher exists: the recorder and the controller
    subscribe the desired state long before the gain scheduler (loading its tables) creates its
    writer (the likely cause of the recorder, reading volatile, lacking the first 6 and 21 desired
    states of two CI runs). And the graph is only this probe's view; DDS matches each writer and
    reader pair in their own two processes.
    """
    import rclpy

    rclpy.init()
    node = rclpy.create_node('balance_demo_probe')
    summaries: dict[str, dict[str, int]] = {}

    def on_diagnostics(message: DiagnosticArray) -> None:
        for status in message.status:
            values = {value.key: value.value for value in status.values}
            if values.get('event') == 'summary' and status.name in nodes:
                summaries[status.name] = {
                    key: int(value) for key, value in values.items()
                    if key.startswith((MATCHED_SUBSCRIBERS, MATCHED_PUBLISHERS))}

    node.create_subscription(DiagnosticArray, interfaces.DIAGNOSTICS, on_diagnostics, RELIABLE)
    try:
        deadline = time.monotonic() + timeout
        problems = ['not checked']
        while time.monotonic() < deadline and not suite.failed():
            counts = {t: node.count_subscribers(t) for t in expected}
            problems = [f'{topic} has {counts[topic]} of {n} subscribers'
                        for topic, n in expected.items() if counts[topic] < n]
            problems += unmatched(expected, summaries, nodes)
            if not problems:
                return
            rclpy.spin_once(node, timeout_sec=0.1)
        raise BalanceError(f'nodes did not come up within {timeout:.0f} s ({"; ".join(problems)}; '
                           f'failed: {suite.failed()})')
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


def estimator_settings(model: str, profile: Path | None) -> EstimatorSettings:
    """
    Return the push estimator's settings for the sensors of a robot profile file.

    As the offline chain sets them (``parameters.sensor_node_settings``; the model's own for the
    ideal robot, ``profile`` None).
    """
    robot = load_robot(model_file(model))
    return sensor_node_settings(EstimatorSettings, 'push_estimator', robot, str(robot.spec.path),
                                _robot_profile(profile))


def _robot_profile(profile: Path | None) -> RobotProfile:
    """Return a robot profile file's profile, or the ideal robot's for None."""
    return NOMINAL if profile is None else load_profile(profile)


def sensor_parameters(model: str, profile: Path | None) -> dict[str, dict[str, object]]:
    """
    Return the parameters of the push estimator and gain scheduler for a profile's sensors.

    By node: those that ``parameters.sensor_node_settings`` changes for a robot profile file (none
    for the ideal robot).
    """
    robot = load_robot(model_file(model))
    sensors = _robot_profile(profile)
    changed: dict[str, dict[str, object]] = {}
    for node in SENSOR_RULES:
        cls = NODE_SETTINGS[node]
        exact = node_settings(cls, node, robot, str(robot.spec.path))
        noisy = sensor_node_settings(cls, node, robot, str(robot.spec.path), sensors)
        changed[node] = {f.name: getattr(noisy, f.name) for f in fields(noisy)
                         if getattr(noisy, f.name) != getattr(exact, f.name)}
    return changed


def run_scenario(
    bag: Path, output: Path, tail: float, timeout: float, common: dict[str, object] | None = None,
    scheduled: bool = True, model: str = DEFAULT_MODEL, tables: dict[PushKind, Path] | None = None,
    mode: str = 'lockstep', executor: str | None = None, container: Collection[str] = (),
    cpu: dict[str, float] | None = None, profile: Path | None = None,
    real_time_factor: float = 1.0,
) -> tuple[RunRecord, RunSummary, list[str]]:
    """
    Run the suite of a model on a push bag; returns the recorded run, its summary and problems.

    ``mode`` is the simulator's and the controller's (``lockstep`` or ``realtime``); ``common``
    overrides parameters of every node (e.g. control_period); without ``scheduled`` the estimator
    and scheduler are left out and the controller keeps its startup gains (to time the controller
    alone); ``tables`` replace the parameter file's; ``executor`` is every node's
    (``BALANCE_ROS_EXECUTOR``); ``container`` names the nodes hosted in one ``suite`` process (the
    player always runs alone); ``cpu``, if given, receives each process's CPU seconds at the end of
    the scenario; ``profile`` is the simulator's robot profile file (none: the ideal robot), for
    whose sensors the estimator and scheduler are set (:func:`sensor_parameters`);
    ``real_time_factor`` the realtime simulator's pace (sim seconds per wall second).
    """
    output.mkdir(parents=True, exist_ok=True)
    isolate()
    env = dict(os.environ)
    if executor is not None:
        env[EXECUTOR_VARIABLE] = executor
    suite = Suite(env, output, REPO / 'config' / f'{model}.yaml', dict(common or {}))
    scheduler = {'impulse_table': str(tables[PushKind.IMPULSE]),
                 'constant_table': str(tables[PushKind.CONSTANT])} if tables else {}
    controller = {'startup_table': str(tables[PushKind.IMPULSE])} if tables else {}
    controller['mode'] = mode
    run_bag = output / 'run_bag'
    problems: list[str] = []
    print(f"ROS_DOMAIN_ID={env['ROS_DOMAIN_ID']} (localhost only); node logs in {output}/",
          file=sys.stderr)
    # the recorder subscribes everything; estimator and controller take the joint states, the
    # scheduler the estimate, the controller the schedule; before the simulator starts, the
    # recorder alone reads the push requests
    expected = {interfaces.JOINT_STATES: 3 if scheduled else 2, interfaces.EFFORT_COMMANDS: 1,
                interfaces.PUSH_REQUEST: 1}
    if scheduled:
        expected |= {interfaces.PUSH_ESTIMATE: 2, interfaces.DESIRED_STATE: 2,
                     interfaces.GAINS: 2}
    overrides: dict[str, dict[str,
                              object]] = {'recorder': {'output': str(run_bag), 'overwrite': True}}
    if scheduled:
        sensors = sensor_parameters(model, profile)
        overrides |= {'push_estimator': sensors['push_estimator'],
                      'gain_scheduler': scheduler | sensors['gain_scheduler']}
    # the player (always in its own process) starts once the simulator and the recorder are
    # matched to it; the simulator, once its own reader is matched to the player
    overrides |= {
        'torque_controller': controller,
        'push_player': {'bag': str(bag), 'tail': float(tail), 'exit_when_done': True,
                        'min_subscribers': 2, 'wait_timeout': STARTUP_TIMEOUT},
        'simulator': {'mode': mode, 'min_subscribers': expected[interfaces.JOINT_STATES],
                      'min_push_publishers': 1, 'real_time_factor': float(real_time_factor)}
        | ({'profile': str(profile)} if profile else {})}
    try:
        if container:
            suite.start(
                'suite',
                hosted={name: extra
                        for name, extra in overrides.items() if name in container})
        for name, extra in overrides.items():
            if name not in container:
                if name == 'simulator':  # last, once the others listen and are matched
                    wait_until_matched(expected, [n for n in overrides if n != name],
                                       STARTUP_TIMEOUT, suite)
                suite.start(name, **extra)
        player = suite.processes['push_player']
        deadline = time.monotonic() + timeout
        while player.poll() is None and time.monotonic() < deadline and not suite.failed():
            time.sleep(0.2)
        if player.poll() is None and not suite.failed():
            problems.append(f'the scenario did not finish within {timeout:.0f} s of wall time')
        problems += [
            f'node {n} exited with status {suite.processes[n].returncode} (see {output}/{n}.log)'
            for n in suite.failed()
        ]
    finally:
        if cpu is not None:
            cpu.update(suite.cpu_seconds())
        codes = suite.stop()
    problems += [f'node {n} stopped with status {c}' for n, c in codes.items()
                 if c != 0 and f'node {n} exited' not in ' '.join(problems)]
    robot = load_robot(model_file(model))
    run = read_run(run_bag, robot.joint_names)
    summary = summarize(run, robot)
    if summary.fell:
        problems.append(f'the robot fell: {summary.fall_reason}')
    return run, summary, problems


def print_summary(summary: RunSummary, robot: ContactRobot, tables: str, bag: Path,
                  plot: Path) -> None:
    """Human-readable run summary."""
    units = {
        j: ('m', 'N') if linear else ('rad', 'N·m')
        for j, linear in zip(robot.joint_names, robot.prismatic)
    }
    print(
        f'\nmodel {robot.name} ({len(robot.joint_names)} joints, feet '
        f"{', '.join(c.name for c in robot.contacts)}), "
        f'tables: {tables}')
    print(f'run: {summary.duration:.2f} s of sim time — '
          f"{'FELL: ' + summary.fall_reason if summary.fell else 'recovered (stayed up)'}")
    print('peak |position|: ' + ', '.join(f'{j} {v:.3f} {units[j][0]}'
                                          for j, v in summary.peak_angles.items()))
    print('peak |effort|:   ' + ', '.join(f'{j} {v:.1f} {units[j][1]}'
                                          for j, v in summary.peak_torques.items()))
    lifted = ', '.join(f'{lift.foot} {lift.start:.3f}-{lift.end:.3f} s'
                       for lift in summary.lift_offs)
    print(
        f'feet off the ground: {len(summary.lift_offs)} '
        f"lift-off(s){': ' + lifted if lifted else ' (every foot down throughout)'}"
    )
    print('\npush estimates against the ground truth:')
    print(
        f"  {'t (s)':>7} {'kind':>9} {'true':>9} {'estimate':>9} {'error':>7} {'h true':>7} "
        f"{'h est':>7} {'dir true':>9} {'dir err':>8} {'delay':>8}"
    )
    for e in summary.episodes:
        unit = 'N·s' if e.impulsive else 'N'
        print(
            f"  {e.start:7.2f} {'impulse' if e.impulsive else 'constant':>9} "
            f'{e.true_size:7.2f}{unit:>2} {e.estimated_size:7.2f}{unit:>2} '
            f'{100 * e.size_error:6.1f}% {e.true_height:7.3f} {e.estimated_height:7.3f} '
            f'{round(math.degrees(e.true_direction), 1) + 0.0:7.1f}° '
            f'{math.degrees(e.direction_error):6.1f}° '
            + ('  missed' if math.isinf(e.detection_delay) else
               f'{1000 * e.detection_delay:6.1f}ms'))
    if summary.loop:
        print('\ncontrol loop (from the simulator): ' +
              ', '.join(f'{k} {v:.3g}' for k, v in summary.loop.items()))
    print(f'\nrun bag: {bag}\nplot:    {plot}')


def plot_run(run: RunRecord, robot: ContactRobot, path: Path) -> None:
    """
    Plot the push chain's joints (one panel each) and every effort.

    And the estimated vs true push force along x and y (those the true push has).
    """
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    chain = robot.push_chain_joints()
    linear = dict(zip(robot.joint_names, robot.prismatic))
    groups = [(unit, [j for j in run.joints if linear[j] == is_linear])
              for unit, is_linear in (('torque (N·m)', False), ('force (N)', True))]
    groups = [(unit, joints) for unit, joints in groups if joints]
    rows = len(chain) + len(groups) + 1
    fig, axes = plt.subplots(rows, 1, figsize=(10, 2.2 * rows), sharex=True)
    for ax, joint in zip(axes, chain):
        ax.plot(run.state_time, run.positions[:, run.joints.index(joint)])
        ax.set_ylabel(f"{joint}\n({'m' if linear[joint] else 'rad'})")
    for ax, (unit, joints) in zip(axes[len(chain):], groups):
        for joint in joints:
            ax.plot(run.state_time, run.efforts[:, run.joints.index(joint)], label=joint)
        ax.set_ylabel(unit)
        ax.legend(loc='upper right', ncol=2, fontsize='small')
    pushed = [i for i in (0, 1) if np.any(np.abs(run.push_force[:, i]) > 1e-9)] or [0]
    for i, (true_style, estimate_style) in zip(pushed, (('k', 'r--'), ('b', 'm--'))):
        axis = 'xy'[i]
        axes[-1].plot(run.push_time, run.push_force[:, i], true_style,
                      label=f'true push force ({axis})')
        if run.estimate.size:
            axes[-1].plot(run.estimate_time, run.estimated_force()[:, i], estimate_style,
                          label=f'estimated push force ({axis})')
    peak = max(float(np.max(run.push_size, initial=0.0)), 10.0)
    axes[-1].set_ylim(-1.5 * peak, 1.5 * peak)  # estimates after a fall are off the chart
    axes[-1].set_ylabel('push force (N)')
    axes[-1].set_xlabel('sim time (s)')
    axes[-1].legend(loc='upper right')
    for ax in axes:
        ax.grid(True, alpha=0.3)
    axes[0].set_title(f'balance_ros run ({robot.name}): push chain joints, efforts and the push')
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point."""
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument(
        '--model', default=DEFAULT_MODEL,
        help='model: config/models/<model>.yaml with its parameter file config/<model>.yaml '
        '(default %(default)s; also: lateral)')
    parser.add_argument(
        '--bag', type=Path, help="push bag to replay (default: the model's demo scenario, "
        'bags/mixed_sequence for the sagittal model, bags/lateral_mixed_sequence for the lateral)')
    parser.add_argument(
        '--lqr', action='store_true', help='run on the upright LQR as the only table (written to '
        "the output directory) instead of the model's optimised gain_tables/<model>_*.json")
    parser.add_argument(
        '--output', type=Path, help='where the run bag, logs and plot go (default: out/demo, '
        'out/demo_<model> for another model)')
    parser.add_argument('--tail', type=float, default=3.0,
                        help='sim seconds to keep running after the last push')
    parser.add_argument('--timeout', type=float, default=900.0,
                        help='wall seconds before giving up')
    args = parser.parse_args(argv)
    output = args.output or REPO / 'out' / ('demo' if args.model == DEFAULT_MODEL else
                                            f'demo_{args.model}')
    try:
        robot = load_robot(model_file(args.model))
        bag = args.bag or demo_bag(args.model)
        if args.lqr:
            tables, label = lqr_tables(robot, output /
                                       'tables'), 'upright LQR only (--lqr), not optimised'
        else:
            tables = shipped_tables(robot)
            label = ', '.join(str(p.relative_to(REPO)) for p in tables.values())
        run, summary, problems = run_scenario(bag, output, args.tail, args.timeout,
                                              model=args.model, tables=tables)
        plot = output / 'run.png'
        plot_run(run, robot, plot)
        print_summary(summary, robot, label, output / 'run_bag', plot)
    except BalanceError as exc:
        print(f'demo: {exc}', file=sys.stderr)
        return 2
    for problem in problems:
        print(f'demo: PROBLEM: {problem}', file=sys.stderr)
    return 1 if problems else 0


if __name__ == '__main__':
    sys.exit(main())
