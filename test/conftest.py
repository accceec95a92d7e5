"""
Shared pytest setup: DDS isolation per test process and the repository path.

Test runs on the same machine (parallel sessions, CI, xdist workers) must never discover each
other's ROS 2 participants, so every pytest process keeps DDS traffic on localhost and claims
its own ROS_DOMAIN_ID (balance_ros.tools.domain: a lock file per domain, which no other live
balance_ros process holds). This happens in pytest_configure, before any test module can
import rclpy or create a context.
"""
from pathlib import Path
from typing import TYPE_CHECKING

import pytest

if TYPE_CHECKING:
    from balance_ros.core.model.robot import RobotModel


def pytest_configure(config: pytest.Config) -> None:
    """
    Give this test process its own ROS domain (balance_ros.tools.domain: 1..101, locked).

    Keep discovery on localhost, and load the nodes' Fast DDS profile.
    """
    from balance_ros.nodes.common import use_dds_profile
    from balance_ros.tools.domain import isolate

    isolate()
    use_dds_profile()  # the test's own peers use the nodes' DDS profile too
    # The ament lint tests' markers (test_flake8.py, test_pep257.py), as ament_lint registers them.
    config.addinivalue_line('markers', 'linter: marks the linter tests')
    config.addinivalue_line('markers', 'flake8: marks tests checking for flake8 compliance')
    config.addinivalue_line('markers', 'pep257: marks tests checking for pep257 compliance')


@pytest.fixture(scope='session')
def repo_root() -> Path:
    """Root directory of the balance_ros repository."""
    return Path(__file__).resolve().parent.parent


# Shared fixtures of the ROS-free core tests (test_core_*.py). balance_ros is imported lazily so
# that test modules which never use these fixtures do not import it.
@pytest.fixture(scope='session')
def sagittal_urdf(repo_root: Path) -> Path:
    """Return the shipped sagittal URDF."""
    return repo_root / 'urdf' / 'sagittal.urdf'


@pytest.fixture(scope='session')
def sagittal_model(sagittal_urdf: Path) -> 'RobotModel':
    """
    Return the sagittal two-link model.

    Loaded once per session (compiled-function caches key on it).
    """
    from balance_ros.core.model.robot import load_model
    return load_model(sagittal_urdf)


@pytest.fixture(scope='session')
def optimize_config_path(repo_root: Path) -> Path:
    """Return the shipped optimisation config of the sagittal tables."""
    return repo_root / 'config' / 'optimize_sagittal.yaml'
