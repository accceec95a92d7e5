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


# Shared fixtures of the ROS-free core tests (test_core_*.py). balance_ros is imported lazily so
# that test modules which never use these fixtures do not import it.
from typing import TYPE_CHECKING  # noqa: E402

if TYPE_CHECKING:
    from balance_ros.core.model.robot import RobotModel


@pytest.fixture(scope='session')
def sagittal_urdf(repo_root: Path) -> Path:
    """The shipped sagittal URDF."""
    return repo_root / 'urdf' / 'sagittal.urdf'


@pytest.fixture(scope='session')
def sagittal_model(sagittal_urdf: Path) -> 'RobotModel':
    """The sagittal two-link model, loaded once per session (compiled-function caches key on it)."""
    from balance_ros.core.model.robot import load_model
    return load_model(sagittal_urdf)


@pytest.fixture(scope='session')
def optimize_config_path(repo_root: Path) -> Path:
    """The shipped optimisation config of the sagittal tables."""
    return repo_root / 'config' / 'optimize_sagittal.yaml'
