"""The main job (`make demo`): the whole node suite over DDS on a recorded push scenario.

Starts every node as its own process on a private ROS domain with localhost discovery,
records the run, replays a push bag in lockstep, stops everything cleanly, and prints a
summary (recovered or fell, peaks, estimator error against the ground truth, loop latency)
plus a plot of angles, torques and estimated vs true push.  Exits non-zero if anything failed.
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml

from balance_ros.core.io import interfaces
from balance_ros.core.errors import BalanceError
from balance_ros.core.model.robot import load_model
from balance_ros.core.io.run_analysis import RunRecord, RunSummary, read_run, summarize

REPO = Path(__file__).resolve().parents[2]
SCHEDULING_NODES = ("push_estimator", "gain_scheduler")


@dataclass
class Suite:
    """The node processes of one run, started in order and stopped in reverse."""

    env: dict[str, str]
    log_dir: Path
    common: dict[str, object] = field(default_factory=dict)
    processes: dict[str, subprocess.Popen] = field(default_factory=dict)

    def start(self, name: str, **overrides: object) -> subprocess.Popen:
        """Start ``balance_ros.nodes.<name>`` with config/sagittal.yaml plus the run's common
        and per-node overrides.

        Overrides go in a second parameter file under the node's own name: node-specific
        entries of the first file would otherwise win over ``-p`` (which applies to all nodes).
        """
        args = [sys.executable, "-m", f"balance_ros.nodes.{name}", "--ros-args",
                "--params-file", str(REPO / "config" / "sagittal.yaml")]
        overrides = {**self.common, **overrides}
        if overrides:
            path = self.log_dir / f"{name}.params.yaml"
            path.write_text(yaml.safe_dump({name: {"ros__parameters": overrides}}))
            args += ["--params-file", str(path)]
        log = open(self.log_dir / f"{name}.log", "w")
        process = subprocess.Popen(args, env=self.env, stdout=log, stderr=subprocess.STDOUT, cwd=REPO)
        self.processes[name] = process
        return process

    def failed(self) -> list[str]:
        """Nodes that exited on their own with a non-zero status."""
        return [n for n, p in self.processes.items() if p.poll() not in (None, 0)]

    def stop(self, timeout: float = 15.0) -> dict[str, int]:
        """SIGINT every node (reverse start order), then SIGKILL stragglers; exit codes."""
        for process in reversed(list(self.processes.values())):
            if process.poll() is None:
                process.send_signal(signal.SIGINT)
        codes = {}
        deadline = time.monotonic() + timeout
        for name, process in self.processes.items():
            try:
                codes[name] = process.wait(max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                process.kill()
                codes[name] = process.wait()
        return codes


def _private_domain() -> str:
    """A ROS domain of this process's own (1..101, valid with localhost discovery)."""
    return str(1 + os.getpid() % 101)


def wait_for_subscribers(expected: dict[str, int], timeout: float, suite: Suite) -> None:
    """Block until each topic has the expected number of subscribers (DDS discovery done)."""
    import rclpy

    rclpy.init()
    node = rclpy.create_node("balance_demo_probe")
    try:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline and not suite.failed():
            if all(node.count_subscribers(t) >= n for t, n in expected.items()):
                return
            rclpy.spin_once(node, timeout_sec=0.1)
        counts = {t: node.count_subscribers(t) for t in expected}
        raise BalanceError(f"nodes did not come up within {timeout:.0f} s (subscribers: {counts}, "
                           f"failed: {suite.failed()})")
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


def run_scenario(
    bag: Path, output: Path, tail: float, timeout: float,
    common: dict[str, object] | None = None, scheduled: bool = True,
) -> tuple[RunRecord, RunSummary, list[str]]:
    """Run the suite on a push bag; returns the recorded run, its summary and problems.

    ``common`` overrides parameters of every node (e.g. control_period); without
    ``scheduled`` the estimator and scheduler are left out and the controller keeps its
    startup gains (to time the controller alone).
    """
    output.mkdir(parents=True, exist_ok=True)
    os.environ.update(ROS_DOMAIN_ID=_private_domain(), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    env = dict(os.environ)
    suite = Suite(env, output, dict(common or {}))
    run_bag = output / "run_bag"
    problems: list[str] = []
    print(f"ROS_DOMAIN_ID={env['ROS_DOMAIN_ID']} (localhost only); node logs in {output}/", file=sys.stderr)
    try:
        suite.start("recorder", output=str(run_bag), overwrite=True)
        for name in (*SCHEDULING_NODES, "torque_controller") if scheduled else ("torque_controller",):
            suite.start(name)
        # the recorder subscribes everything; estimator and controller take the joint states
        expected = {interfaces.JOINT_STATES: 3 if scheduled else 2, interfaces.EFFORT_COMMANDS: 1}
        if scheduled:
            expected[interfaces.PUSH_ESTIMATE] = 2
        wait_for_subscribers(expected, 60.0, suite)
        suite.start("simulator", mode="lockstep", min_subscribers=expected[interfaces.JOINT_STATES])
        player = suite.start("push_player", bag=str(bag), tail=float(tail), exit_when_done=True)
        deadline = time.monotonic() + timeout
        while player.poll() is None and time.monotonic() < deadline and not suite.failed():
            time.sleep(0.2)
        if player.poll() is None and not suite.failed():
            problems.append(f"the scenario did not finish within {timeout:.0f} s of wall time")
        problems += [f"node {n} exited with status {suite.processes[n].returncode} (see {output}/{n}.log)"
                     for n in suite.failed()]
    finally:
        codes = suite.stop()
    problems += [f"node {n} stopped with status {c}" for n, c in codes.items()
                 if c not in (0, -signal.SIGINT) and f"node {n} exited" not in " ".join(problems)]
    model = load_model(REPO / "urdf" / "sagittal.urdf")
    run = read_run(run_bag, model.joint_names)
    summary = summarize(run, model)
    if summary.fell:
        problems.append(f"the robot fell: {summary.fall_reason}")
    return run, summary, problems


def print_summary(summary: RunSummary, bag: Path, plot: Path) -> None:
    """Human-readable run summary."""
    print(f"\nrun: {summary.duration:.2f} s of sim time — "
          f"{'FELL: ' + summary.fall_reason if summary.fell else 'recovered (stayed up)'}")
    print("peak |angle| (rad): " + ", ".join(f"{j} {v:.3f}" for j, v in summary.peak_angles.items()))
    print("peak |torque| (Nm): " + ", ".join(f"{j} {v:.1f}" for j, v in summary.peak_torques.items()))
    print("\npush estimates against the ground truth:")
    print(f"  {'t (s)':>7} {'kind':>9} {'true':>9} {'estimate':>9} {'error':>7} {'h true':>7} {'h est':>7} {'delay':>8}")
    for e in summary.episodes:
        unit = "N·s" if e.impulsive else "N"
        print(f"  {e.start:7.2f} {'impulse' if e.impulsive else 'constant':>9} {e.true_size:7.2f}{unit:>2}"
              f" {e.estimated_size:7.2f}{unit:>2} {100 * e.size_error:6.1f}% {e.true_height:7.3f}"
              f" {e.estimated_height:7.3f} {1000 * e.detection_delay:6.1f}ms")
    if summary.loop:
        print("\ncontrol loop (from the simulator): " + ", ".join(f"{k} {v:.3g}" for k, v in summary.loop.items()))
    print(f"\nrun bag: {bag}\nplot:    {plot}")


def plot_run(run: RunRecord, path: Path) -> None:
    """Angles, torques and estimated vs true push force over time."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(3, 1, figsize=(10, 9), sharex=True)
    for k, joint in enumerate(run.joints):
        axes[0].plot(run.state_time, run.positions[:, k], label=joint)
        axes[1].plot(run.state_time, run.efforts[:, k], label=joint)
    axes[0].set_ylabel("angle (rad)")
    axes[1].set_ylabel("torque (Nm)")
    axes[2].plot(run.push_time, run.push_force, "k", label="true push force (x)")
    if run.estimate.size:
        signed = run.estimate_field("force") * np.cos(run.estimate_field("direction"))
        axes[2].plot(run.estimate_time, signed, "r--", label="estimated push force (x)")
    peak = max(float(np.max(np.abs(run.push_force), initial=0.0)), 10.0)
    axes[2].set_ylim(-1.5 * peak, 1.5 * peak)  # estimates after a fall are off the chart
    axes[2].set_ylabel("push force (N)")
    axes[2].set_xlabel("sim time (s)")
    for ax in axes:
        ax.grid(True, alpha=0.3)
        ax.legend(loc="upper right")
    axes[0].set_title("balance_ros run: joint angles, torques and the push")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--bag", type=Path, default=REPO / "bags" / "mixed_sequence",
                        help="push bag to replay (default: bags/mixed_sequence, like the paper's Fig. 5)")
    parser.add_argument("--output", type=Path, default=REPO / "out" / "demo", help="where the run bag, logs and plot go")
    parser.add_argument("--tail", type=float, default=3.0, help="sim seconds to keep running after the last push")
    parser.add_argument("--timeout", type=float, default=300.0, help="wall seconds before giving up")
    args = parser.parse_args(argv)
    try:
        run, summary, problems = run_scenario(args.bag, args.output, args.tail, args.timeout)
        plot = args.output / "run.png"
        plot_run(run, plot)
        print_summary(summary, args.output / "run_bag", plot)
    except BalanceError as exc:
        print(f"demo: {exc}", file=sys.stderr)
        return 2
    for problem in problems:
        print(f"demo: PROBLEM: {problem}", file=sys.stderr)
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
