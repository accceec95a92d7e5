"""The repository is a valid ament_python package that colcon builds and installs completely."""
import json
import os
from pathlib import Path
import shutil
import subprocess
import sys

from catkin_pkg.package import parse_package
import pytest

PACKAGE = 'balance_ros'
SHARE_DIRS = ('config', 'urdf', 'gain_tables', 'bags', 'launch')
# Top-level repository entries that the colcon build reads.
BUILD_INPUTS = ('package.xml', 'setup.py', 'setup.cfg', 'resource', PACKAGE, *SHARE_DIRS)
BUILD_TIMEOUT_S = 600

# Runs setup.py with setuptools.setup replaced, printing the keyword arguments it was given.
CAPTURE_SETUP_KWARGS = """
import json, runpy, setuptools
captured = {}
setuptools.setup = lambda **kwargs: captured.update(kwargs)
runpy.run_path('setup.py', run_name='__main__')
print(json.dumps({'entry_points': captured['entry_points']}))
"""


def console_scripts(repo_root: Path) -> dict[str, str]:
    """setup.py's console scripts: name -> 'module:function'."""
    out = subprocess.run(
        [sys.executable, '-c', CAPTURE_SETUP_KWARGS],
        cwd=repo_root, capture_output=True, text=True, check=True, timeout=60,
    ).stdout
    scripts = json.loads(out.splitlines()[-1])['entry_points']['console_scripts']
    return {
        name.strip(): target.strip()
        for name, target in (spec.split('=', 1) for spec in scripts)
    }


def console_script_names(repo_root: Path) -> list[str]:
    """Names of the console scripts declared in setup.py's entry points."""
    return list(console_scripts(repo_root))


def package_files(repo_root: Path) -> list[Path]:
    """Build inputs (tracked, or untracked and not ignored), relative to the repository root."""
    out = subprocess.run(
        ['git', 'ls-files', '-z', '--cached', '--others', '--exclude-standard'],
        cwd=repo_root, capture_output=True, text=True, check=True, timeout=60,
    ).stdout
    paths = {Path(p) for p in out.split('\0') if p}
    return sorted(p for p in paths if p.parts[0] in BUILD_INPUTS and (repo_root / p).is_file())


def share_files(repo_root: Path) -> list[Path]:
    """Repository files that must be installed under share/balance_ros/."""
    return [p for p in package_files(repo_root) if p.parts[0] in SHARE_DIRS]


@pytest.fixture(scope='module', params=[False, True], ids=['install', 'symlink-install'])
def install_dir(
    request: pytest.FixtureRequest, repo_root: Path, tmp_path_factory: pytest.TempPathFactory,
) -> Path:
    """
    Build a copy of the package with colcon in a temporary workspace; return its install base.

    Both the plain build (as on a robot) and `--symlink-install` (as developers build) are covered.
    """
    workspace = tmp_path_factory.mktemp('colcon_ws')
    source = workspace / 'src' / PACKAGE
    for rel in package_files(repo_root):
        (source / rel).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(repo_root / rel, source / rel)
    bin_dir = Path(sys.executable).parent
    env = {
        **os.environ,
        'PATH': f'{bin_dir}{os.pathsep}{os.environ.get("PATH", "")}',
        'COLCON_HOME': str(workspace / 'colcon_home'),
    }
    result = subprocess.run(
        [str(bin_dir / 'colcon'), '--log-base', str(workspace / 'log'), 'build',
         '--base-paths', str(workspace / 'src'),
         '--build-base', str(workspace / 'build'),
         '--install-base', str(workspace / 'install'),
         '--event-handlers', 'console_cohesion+', 'console_start_end-', 'status-',
         'terminal_title-', 'desktop_notification-',
         *(['--symlink-install'] if request.param else [])],
        cwd=workspace, env=env, capture_output=True, text=True, timeout=BUILD_TIMEOUT_S,
    )
    assert result.returncode == 0, ('colcon build '
                                    f'failed:\n{result.stdout[-4000:]}\n{result.stderr[-4000:]}')
    return workspace / 'install'


def test_package_xml_is_valid_ament_python(repo_root: Path) -> None:
    """package.xml passes catkin_pkg validation and declares the ament_python build type."""
    package = parse_package(str(repo_root / 'package.xml'))
    package.validate()
    assert package.name == PACKAGE
    assert package.get_build_type() == 'ament_python'


def test_colcon_identifies_ament_python(repo_root: Path) -> None:
    """Colcon sees the repository as a ros.ament_python package, not a plain Python one."""
    bin_dir = Path(sys.executable).parent
    result = subprocess.run(
        [str(bin_dir / 'colcon'), 'list', '--base-paths', str(repo_root)],
        cwd=repo_root, capture_output=True, text=True, check=True, timeout=120,
        env={**os.environ, 'COLCON_LOG_PATH': os.devnull},
    )
    assert result.stdout.split() == [PACKAGE, str(repo_root), '(ros.ament_python)']


def test_console_scripts_installed(repo_root: Path, install_dir: Path) -> None:
    """Every console script of setup.py is an executable where `ros2 run` looks."""
    names = console_script_names(repo_root)
    assert names, 'setup.py declares no console scripts'
    lib_dir = install_dir / PACKAGE / 'lib' / PACKAGE
    for name in names:
        script = lib_dir / name
        assert script.is_file(), f'{name} not installed in {lib_dir}'
        assert os.access(script, os.X_OK), f'{script} is not executable'


def test_ament_index_marker_and_manifest_installed(install_dir: Path) -> None:
    """The ament resource index marker and package.xml are installed."""
    prefix = install_dir / PACKAGE
    assert (prefix / 'share' / 'ament_index' / 'resource_index' / 'packages' / PACKAGE).is_file()
    assert (prefix / 'share' / PACKAGE / 'package.xml').is_file()


def test_share_dirs_installed(repo_root: Path, install_dir: Path) -> None:
    """
    Every file under config/, urdf/, gain_tables/.

    bags/ and launch/ lands in share/balance_ros/.
    """
    share = install_dir / PACKAGE / 'share' / PACKAGE
    missing = [str(rel) for rel in share_files(repo_root) if not (share / rel).is_file()]
    assert not missing, f'not installed under {share}: {missing}'


def test_ament_index_finds_share_dir(install_dir: Path) -> None:
    """ament_index_python resolves the package's share directory from the install prefix."""
    prefix = install_dir / PACKAGE
    result = subprocess.run(
        [sys.executable, '-c',
         'from ament_index_python.packages import get_package_share_directory as share;'
         f'print(share({PACKAGE!r}))'],
        env={**os.environ, 'AMENT_PREFIX_PATH': str(prefix)},
        capture_output=True, text=True, check=True, timeout=60,
    )
    assert Path(result.stdout.strip()).resolve() == (prefix / 'share' / PACKAGE).resolve()


def test_node_executables_go_through_the_launcher(repo_root: Path) -> None:
    """
    Every node executable of setup.py is the launcher's function.

    Of its name (shutdown signals caught before the node's imports), and the launcher knows exactly
    those.
    """
    from balance_ros.nodes import launcher

    nodes = {name: target for name, target in console_scripts(repo_root).items()
             if target.startswith('balance_ros.nodes')}
    assert nodes == {name: f'balance_ros.nodes.launcher:{name}' for name in launcher.EXECUTABLES}
