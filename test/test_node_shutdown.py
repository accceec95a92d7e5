"""
Shutdown over real DDS: SIGINT or SIGTERM to the whole process group of the suite.

Twice in a row (a terminal's Ctrl-C under ``ros2 launch`` delivers two), during start-up, during
the run or while the recorder finalises, always ends every node with status 0, no traceback, and a
run bag that opens. Nodes are started from Python with SIGINT at its default disposition (a shell's
background job would inherit it ignored and hide the bug), in their own process group.  The same
for the one-process ``suite`` container.
"""

from __future__ import annotations

import os
from pathlib import Path
import signal
import subprocess
import sys
import time

from balance_ros.core.io import interfaces
from balance_ros.core.io.bag_io import BagReader
from balance_ros.nodes.signals import STACK_SIGNAL
from balance_ros.tools.demo import REPO
import pytest
import rclpy
from rosbags.rosbag2 import Reader

NODES = ('recorder', 'push_estimator', 'gain_scheduler', 'torque_controller', 'simulator',
         'push_player')
PARAMETERS = REPO / 'config' / 'sagittal.yaml'
SECOND_SIGNAL_AFTER = 0.05
"""Wall seconds between the two signals (launch forwards the terminal's within milliseconds)."""


def _default_signals() -> None:
    """In the child before exec: SIGINT and SIGTERM at their default disposition."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)


def _discovered(timeout: float) -> None:
    """
    Until the graph shows the estimator.

    Controller and recorder on /joint_states and the controller's commands with the recorder
    listening (as the demo waits before the simulator).
    """
    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        probe = rclpy.create_node('shutdown_test_probe', context=context)
        deadline = time.monotonic() + timeout
        while not (probe.count_subscribers(interfaces.JOINT_STATES) >= 3
                   and probe.count_subscribers(interfaces.EFFORT_COMMANDS) >= 1
                   and probe.count_publishers(interfaces.EFFORT_COMMANDS) >= 1):
            assert time.monotonic() < deadline, 'the nodes were not discovered'
            time.sleep(0.05)
        time.sleep(0.5)  # the nodes' own endpoints match too
    finally:
        rclpy.shutdown(context=context)


def _start(tmp_path: Path, container: bool, wait: bool) -> dict[str, subprocess.Popen]:
    """
    Return the sagittal suite (lockstep, the mixed bag) in one new process group; logs in tmp_path.

    With ``wait``, separate processes are given time to discover each other before the simulator
    and the player start.
    """
    overrides = tmp_path / 'overrides.yaml'
    overrides.write_text(
        f"recorder:\n  ros__parameters:\n    output: {tmp_path / 'run_bag'}\n"
        f"push_player:\n  ros__parameters:\n    bag: {REPO / 'bags' / 'mixed_sequence'}\n"
        # lockstep starts once the estimator, the controller and the recorder listen
        'simulator:\n  ros__parameters:\n    min_subscribers: 3\n')
    ros_args = ['--ros-args', '--params-file', str(PARAMETERS), '--params-file', str(overrides)]
    commands = ({'suite': ['suite', '--nodes', *NODES]}
                if container else {name: [name]
                                   for name in NODES})
    processes: dict[str, subprocess.Popen] = {}
    for name, (module, *options) in commands.items():
        if name == 'simulator' and wait:
            _discovered(120.0)
        group = next(iter(processes.values())).pid if processes else 0
        processes[name] = subprocess.Popen(
            [sys.executable, '-m', 'balance_ros.nodes', module, *options, *ros_args],
            stdout=open(tmp_path / f'{name}.log', 'w'), stderr=subprocess.STDOUT, cwd=REPO,
            process_group=group, preexec_fn=_default_signals)
    return processes


def _wait_until_caught(process: subprocess.Popen, numbers: tuple[int, ...],
                       timeout: float) -> None:
    """Until a process has a handler of each signal (Linux /proc: SigCgt)."""
    deadline = time.monotonic() + timeout
    mask = sum(1 << (n - 1) for n in numbers)
    while True:
        status = Path(f'/proc/{process.pid}/status').read_text()
        caught = int(next(line for line in status.splitlines()
                          if line.startswith('SigCgt:')).split()[1], 16)
        if caught & mask == mask:
            return
        if time.monotonic() > deadline or process.poll() is not None:
            raise AssertionError(f'process {process.args} never caught signals {numbers}')
        time.sleep(0.005)


def _exit_codes(processes: dict[str, subprocess.Popen], tmp_path: Path,
                timeout: float) -> dict[str, int]:
    """
    Return each process's exit status once all have exited, within ``timeout`` s in all.

    A process still running then is asked for its threads' stacks (``signals.STACK_SIGNAL``, to
    its log), killed with the rest of the group, and the test fails with that log.
    """
    deadline = time.monotonic() + timeout
    codes = {}
    for name, process in processes.items():
        try:
            codes[name] = process.wait(timeout=max(deadline - time.monotonic(), 0.1))
        except subprocess.TimeoutExpired:
            process.send_signal(STACK_SIGNAL)
            time.sleep(1.0)
            os.killpg(next(iter(processes.values())).pid, signal.SIGKILL)
            pytest.fail(f'{name} had not exited {timeout:g} s after the signals; its log, '
                        f"with its threads' stacks:\n{(tmp_path / f'{name}.log').read_text()}")
    return codes


def _wait_for(path: Path, text: str, timeout: float) -> None:
    """Until a log file holds a text."""
    deadline = time.monotonic() + timeout
    while text not in (path.read_text() if path.exists() else ''):
        if time.monotonic() > deadline:
            raise AssertionError(f'{path.name} never logged {text!r}:\n{path.read_text()}')
        time.sleep(0.05)


@pytest.mark.parametrize('container', [False, True], ids=['processes', 'container'])
@pytest.mark.parametrize('moment', ['start-up', 'run', 'finalisation'])
@pytest.mark.parametrize('number', [signal.SIGINT, signal.SIGTERM], ids=['SIGINT', 'SIGTERM'])
def test_two_signals_to_the_group_end_every_node_cleanly(
        tmp_path: Path, number: int, moment: str, container: bool) -> None:
    processes = _start(tmp_path, container, wait=moment != 'start-up')
    group = next(iter(processes.values())).pid
    player_log = tmp_path / ('suite.log' if container else 'push_player.log')
    recorder_log = tmp_path / ('suite.log' if container else 'recorder.log')
    if moment == 'start-up':
        # the nodes are being built (heavy imports): once each process has caught the shutdown
        # signals, which the launcher does first (before that, Python itself dies of a signal)
        for process in processes.values():
            _wait_until_caught(process, (signal.SIGINT, signal.SIGTERM), 60.0)
    else:
        _wait_for(player_log, 'request for', 120.0)  # the loop runs: sim time goes on
        time.sleep(2.0 if moment == 'run' else 0.5)
    os.killpg(group, number)
    if moment == 'finalisation':
        # the second signal once the recorder is finalising (it logs its first shutdown line)
        _wait_for(recorder_log, 'shutting down', 30.0)
    else:
        time.sleep(SECOND_SIGNAL_AFTER)
    os.killpg(group, number)
    codes = _exit_codes(processes, tmp_path, 60.0)
    logs = {name: (tmp_path / f'{name}.log').read_text() for name in processes}
    assert codes == dict.fromkeys(processes, 0), (codes, logs)
    for name, log in logs.items():
        assert 'Traceback' not in log, (name, log)
    bag = tmp_path / 'run_bag'
    if moment == 'start-up' and not (bag / 'metadata.yaml').exists():
        # signalled before the recorder was built: no bag was begun
        assert not any(bag.glob('*.mcap')), logs
        return
    reader = BagReader(bag)
    with Reader(bag) as independent:
        assert independent.message_count == reader.message_total
    if moment != 'start-up':
        # the loop ran, and from the first command the recorder heard (it may match the
        # controller's publisher a few periods into the run) every joint state's command is in the
        # bag, but perhaps the last one's (and one at the first: log times are the recorder's
        # /clock, which may lag a period): the shutdown lost nothing the recorder had been sent
        logged = {topic: [m.log_time_ns for m in reader.messages([topic])]
                  for topic in (interfaces.JOINT_STATES, interfaces.EFFORT_COMMANDS)}
        states, commands = logged[interfaces.JOINT_STATES], logged[interfaces.EFFORT_COMMANDS]
        assert len(states) > 10 and commands, {
            topic: len(times)
            for topic, times in logged.items()
        }
        assert len(commands) >= sum(1 for t in states if t >= commands[0]) - 2, (len(commands),
                                                                                 len(states))


STACK_PROBE = """
import os, signal, sys, time
from balance_ros.nodes.signals import STACK_SIGNAL, ShutdownOnSignal
signals = ShutdownOnSignal.install()
os.kill(os.getpid(), STACK_SIGNAL)
time.sleep(0.5)
print('requested' if signals.requested.is_set() else 'running', flush=True)
"""


def test_the_stack_signal_dumps_every_thread_and_does_not_stop_the_node() -> None:
    """
    Dump the stacks on SIGUSR1 and go on.

    What a supervisor (``tools.demo.Suite.stop``) asks of a node that does not stop: every thread's
    stack on stderr (the shutdown watcher's among them), and no shutdown request.
    """
    result = subprocess.run([sys.executable, '-c', STACK_PROBE], capture_output=True, text=True,
                            timeout=60.0, cwd=REPO)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == 'running'
    assert 'Current thread' in result.stderr and '_watch' in result.stderr, result.stderr
