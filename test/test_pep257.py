"""
ament_pep257 over the package.

With ament's default convention (as `ros2 pkg create` ships it).
"""
from pathlib import Path

from ament_pep257.main import main
import pytest

# Colcon's and the tools' output trees: not the package's code.
GENERATED = ['build', 'install', 'log', 'out']


@pytest.mark.linter
@pytest.mark.pep257
def test_pep257(repo_root: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """No pep257 error in the package's docstrings."""
    monkeypatch.chdir(repo_root)
    rc = main(argv=['.', 'test', '--exclude', *GENERATED])
    assert rc == 0, 'Found code style errors / warnings'
