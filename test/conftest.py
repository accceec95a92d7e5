"""Shared pytest setup: DDS isolation per test process and the repository path.

Test runs on the same machine (parallel sessions, CI, xdist workers) must never discover each
other's ROS 2 participants, so every pytest process keeps DDS traffic on localhost and picks its
own ROS_DOMAIN_ID from its pid. This happens in pytest_configure, before any test module can
import rclpy or create a context.
"""
import os
from pathlib import Path

import pytest

# With discovery restricted to localhost, Fast DDS accepts domain ids 0..101 on Linux.
MAX_DOMAIN_ID = 101


def pytest_configure(config: pytest.Config) -> None:
    """Give this test process its own ROS domain (1..101) and keep discovery on localhost."""
    os.environ['ROS_DOMAIN_ID'] = str(1 + os.getpid() % MAX_DOMAIN_ID)
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'


@pytest.fixture(scope='session')
def repo_root() -> Path:
    """Root directory of the balance_ros repository."""
    return Path(__file__).resolve().parent.parent
