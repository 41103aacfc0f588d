"""ament_python build of gerotor_ros (also installable with pip into a virtual environment)."""

import importlib.util
import sys
from glob import glob
from pathlib import Path

from setuptools import find_packages, setup

PACKAGE = 'gerotor_ros'


def _executables() -> list[str]:
    """Return the console-script entries of gerotor_ros/executables.py (the one list).

    Loaded by path: the package's dependencies need not exist when setup.py runs.
    """
    path = Path(__file__).resolve().parent / PACKAGE / 'executables.py'
    spec = importlib.util.spec_from_file_location('gerotor_executables', path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses resolve the module by name
    spec.loader.exec_module(module)
    return [e.entry_point for e in module.EXECUTABLES]


setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(exclude=['test', 'test.*', 'bench', 'bench.*']),
    package_data={PACKAGE: ['py.typed', 'ros/*.xml']},
    data_files=[
        ('share/ament_index/resource_index/packages', [f'resource/{PACKAGE}']),
        (f'share/{PACKAGE}', ['package.xml']),
        (f'share/{PACKAGE}/config', sorted(glob('config/*.yaml'))),
        (f'share/{PACKAGE}/config/scenarios', sorted(glob('config/scenarios/*.yaml'))),
        (f'share/{PACKAGE}/config/examples', sorted(glob('config/examples/*.yaml'))),
        (f'share/{PACKAGE}/config/foxglove', sorted(glob('config/foxglove/*.json'))),
        (f'share/{PACKAGE}/config/plotjuggler', sorted(glob('config/plotjuggler/*.xml'))),
        (f'share/{PACKAGE}/config/diagnostics', sorted(glob('config/diagnostics/*.yaml'))),
        (f'share/{PACKAGE}/launch', sorted(glob('launch/*.launch.py'))),
    ],
    # Dependencies are installed from requirements.txt (pins) or by rosdep (package.xml);
    # listing ROS wheels here would make pip replace a real ROS install's rclpy.
    install_requires=[],
    zip_safe=True,
    maintainer='gerotor_ros developers',
    maintainer_email='gerotor-ros@example.com',
    description='Condition monitoring of gerotor pumps driven through an idle gear set.',
    license='Apache-2.0',
    python_requires='>=3.10',
    entry_points={
        'console_scripts': [*_executables(), f'gerotor = {PACKAGE}.cli:main'],
    },
)
