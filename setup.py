"""Build script of the balance_ros ament_python package."""
import os
from pathlib import Path

from setuptools import find_packages, setup

PACKAGE = 'balance_ros'
HERE = Path(__file__).resolve().parent

# Directories installed as-is into share/balance_ros/, keeping their subdirectories.
SHARE_DIRS = ('gain_tables', 'config', 'urdf', 'bags', 'launch')

# Every executable of the package, one 'name = module:function' line each:
# developer tools run from balance_ros.tools, ROS node executables (`ros2 run balance_ros <name>`)
# from balance_ros.nodes.launcher (it catches shutdown signals before the node's imports).
CONSOLE_SCRIPTS = [
    'balance-optimize = balance_ros.tools.optimize:main',
    'balance-report = balance_ros.tools.report:main',
    'balance-demo = balance_ros.tools.demo:main',
    'balance-make-bags = balance_ros.tools.make_bags:main',
    'balance-params = balance_ros.tools.params:main',
    'balance-table = balance_ros.tools.table:main',
    'balance-reference-limits = balance_ros.tools.reference_limits:main',
    'balance-bag = balance_ros.tools.bag:main',
    'simulator = balance_ros.nodes.launcher:simulator',
    'push_estimator = balance_ros.nodes.launcher:push_estimator',
    'gain_scheduler = balance_ros.nodes.launcher:gain_scheduler',
    'torque_controller = balance_ros.nodes.launcher:torque_controller',
    'recorder = balance_ros.nodes.launcher:recorder',
    'push_player = balance_ros.nodes.launcher:push_player',
    'suite = balance_ros.nodes.launcher:suite',
]


def share_data_files(*top_dirs: str) -> list[tuple[str, list[str]]]:
    """
    Map each file under top_dirs to share/<PACKAGE>/<its directory>.

    Absent or empty dirs give nothing.
    """
    entries = []
    for top in top_dirs:
        for directory, subdirs, files in os.walk(HERE / top):
            subdirs.sort()
            if files:
                rel_dir = Path(directory).relative_to(HERE)
                entries.append((
                    str(Path('share') / PACKAGE / rel_dir),
                    [str(rel_dir / name) for name in sorted(files)],
                ))
    return entries


setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(exclude=['test', 'test.*']),
    data_files=[
        ('share/ament_index/resource_index/packages', [f'resource/{PACKAGE}']),
        (f'share/{PACKAGE}', ['package.xml']),
        *share_data_files(*SHARE_DIRS),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='balance_ros maintainers',
    maintainer_email='balance-ros@robotics-lab.org',
    description='Push-aware humanoid standing balance: gain-scheduled full-state feedback.',
    license='Apache-2.0',
    python_requires='>=3.10',
    tests_require=['pytest'],
    entry_points={'console_scripts': CONSOLE_SCRIPTS},
)
