"""
suite: several balance_ros nodes in one process, still separate nodes (like a component container).

    ros2 run balance_ros suite --ros-args --params-file config/sagittal.yaml ros2 run balance_ros
    suite --nodes push_estimator gain_scheduler torque_controller --ros-args ...

Each node keeps its own name, parameters (the node-specific sections of a parameter file apply
as they do to the node's own executable; a plain ``-p name:=value`` applies to every hosted
node), topics and /diagnostics, and talks to the others over DDS as before; all of them share
one executor (``BALANCE_ROS_EXECUTOR``, see ``common.make_executor``) and one shutdown.  A node
that ends its process (the simulator's ``duration``, the player's ``exit_when_done``) ends
every node of the container.  ``ros2 run balance_ros <node>`` runs one node alone as before.
"""

from __future__ import annotations

import argparse
import sys

from balance_ros.nodes.common import run_nodes
from balance_ros.nodes.gain_scheduler import GainSchedulerNode
from balance_ros.nodes.launcher import end_process
from balance_ros.nodes.push_estimator import PushEstimatorNode
from balance_ros.nodes.push_player import PushPlayer
from balance_ros.nodes.recorder import Recorder
from balance_ros.nodes.simulator import SimulatorNode
from balance_ros.nodes.torque_controller import TorqueController
from rclpy.node import Node
from rclpy.utilities import remove_ros_args

NODES: dict[str, type[Node]] = {
    'recorder': Recorder,
    'push_estimator': PushEstimatorNode,
    'gain_scheduler': GainSchedulerNode,
    'torque_controller': TorqueController,
    'simulator': SimulatorNode,
    'push_player': PushPlayer,
}
"""Every node the container can host, by executable name, in the order they are started."""
DEFAULT_NODES = ('recorder', 'push_estimator', 'gain_scheduler', 'torque_controller', 'simulator')
"""The suite without the push player (replaying a bag is a separate choice)."""


def main(argv: list[str] | None = None) -> int:
    """Host the ``--nodes`` (default DEFAULT_NODES) until shutdown."""
    argv = list(sys.argv if argv is None else argv)
    parser = argparse.ArgumentParser(prog='suite', description=__doc__.strip().splitlines()[0])
    parser.add_argument(
        '--nodes', nargs='+', choices=list(NODES), default=list(DEFAULT_NODES), metavar='NODE',
        help=f"nodes to host, any of {', '.join(NODES)} (default: {' '.join(DEFAULT_NODES)})")
    chosen = parser.parse_args(remove_ros_args(argv)[1:]).nodes
    return run_nodes([NODES[name] for name in NODES if name in chosen], argv)


if __name__ == '__main__':
    end_process(main())
