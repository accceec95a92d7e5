"""balance_ros.core never imports rclpy: the math stays usable and testable without ROS."""
import ast
import json
from pathlib import Path
import subprocess
import sys

# Imports every module of balance_ros.core in a fresh interpreter and reports what got loaded.
IMPORT_ALL_CORE = """
import importlib, json, pkgutil, sys
import balance_ros.core as core
names = [info.name for info in pkgutil.walk_packages(core.__path__, core.__name__ + '.')]
for name in names:
    importlib.import_module(name)
print(json.dumps({'modules': names, 'rclpy_loaded': 'rclpy' in sys.modules}))
"""


def test_importing_core_loads_no_rclpy(repo_root: Path) -> None:
    """Importing every module under balance_ros/core leaves rclpy out of sys.modules."""
    result = subprocess.run(
        [sys.executable, '-c', IMPORT_ALL_CORE],
        cwd=repo_root, capture_output=True, text=True, timeout=300,
    )
    assert result.returncode == 0, f'importing balance_ros.core failed:\n{result.stderr[-4000:]}'
    report = json.loads(result.stdout.splitlines()[-1])
    assert not report['rclpy_loaded'], f'rclpy got imported by one of {report["modules"]}'


def test_core_sources_have_no_rclpy_import(repo_root: Path) -> None:
    """No source file under balance_ros/core has an `import rclpy...` or `from rclpy... import`."""
    offenders = []
    for source in sorted((repo_root / 'balance_ros' / 'core').rglob('*.py')):
        for node in ast.walk(ast.parse(source.read_text(), filename=str(source))):
            if isinstance(node, ast.Import):
                modules = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0:
                modules = [node.module or '']
            else:
                continue
            if any(m == 'rclpy' or m.startswith('rclpy.') for m in modules):
                offenders.append(f'{source.relative_to(repo_root)}:{node.lineno}')
    assert not offenders, f'rclpy imported in the ROS-free core at {offenders}'
