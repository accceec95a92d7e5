"""
ament_flake8 over the package.

With ament's default configuration (as `ros2 pkg create` ships it).
"""
from pathlib import Path

from ament_flake8.main import main_with_errors
import pytest

# Colcon's and the tools' output trees: not the package's code.
GENERATED = ['build', 'install', 'log', 'out']


@pytest.mark.flake8
@pytest.mark.linter
def test_flake8(repo_root: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """No flake8 error in the package's Python files (default discovery from the package root)."""
    monkeypatch.chdir(repo_root)
    rc, errors = main_with_errors(argv=['--exclude', *GENERATED])
    assert rc == 0, \
        'Found %d code style errors / warnings:\n' % len(errors) + \
        '\n'.join(errors)
