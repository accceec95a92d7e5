"""
``python -m balance_ros.nodes <executable> [arguments]``.

A node executable, as its console script runs it.
"""

import sys

from balance_ros.nodes.launcher import run_executable

if len(sys.argv) < 2:
    raise SystemExit('usage: python -m balance_ros.nodes <executable> [--ros-args ...]')
run_executable(sys.argv[1], [sys.argv[0], *sys.argv[2:]])
