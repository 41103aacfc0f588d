"""The package builds the ROS way: colcon build, then run an installed executable."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

from conftest import BIN, REPO, NodeProcess

SOURCES = ['package.xml', 'setup.py', 'setup.cfg', 'resource', 'config', 'launch', 'gerotor_ros']


def test_colcon_build_installs_a_runnable_node(tmp_path, ros_env, ros_client):
    src = tmp_path / 'ws' / 'src' / 'gerotor_ros'
    src.mkdir(parents=True)
    for name in SOURCES:
        path = REPO / name
        if path.is_dir():
            shutil.copytree(path, src / name, ignore=shutil.ignore_patterns('__pycache__'))
        else:
            shutil.copy2(path, src / name)
    ws = tmp_path / 'ws'
    build = subprocess.run(
        [str(BIN / 'colcon'), 'build', '--event-handlers', 'console_direct-'],
        cwd=ws,
        capture_output=True,
        text=True,
        env=ros_env,
    )
    assert build.returncode == 0, build.stdout + build.stderr
    install = ws / 'install' / 'gerotor_ros'
    executable = install / 'lib' / 'gerotor_ros' / 'band_rms'
    assert executable.exists()
    assert (install / 'share' / 'gerotor_ros' / 'config' / 'band_rms.yaml').exists()
    assert (
        install / 'share' / 'ament_index' / 'resource_index' / 'packages' / 'gerotor_ros'
    ).exists()

    # What `source install/setup.bash` would set: the install tree first.
    site = next((install / 'lib').glob('python3*/site-packages'))
    env = dict(ros_env)
    env['PYTHONPATH'] = os.pathsep.join([str(site), env.get('PYTHONPATH', '')])
    env['AMENT_PREFIX_PATH'] = os.pathsep.join([str(install), sys.prefix])
    where = subprocess.run(
        [sys.executable, '-c', 'import gerotor_ros; print(gerotor_ros.__file__)'],
        capture_output=True, text=True, env=env, check=True, cwd=tmp_path,
    ).stdout  # fmt: skip
    assert where.startswith(str(site))
    share = install / 'share' / 'gerotor_ros'
    for name in ('config/scenarios/cavitation_onset.yaml', 'config/examples/daq_file.yaml'):
        assert (share / name).exists(), name
    # The installed package finds its scenarios in its share directory (gerotor up NAME).
    found = subprocess.run(
        [sys.executable, '-c',
         'from gerotor_ros.paths import scenario_file; print(scenario_file("cavitation_onset"))'],
        capture_output=True, text=True, env=env, cwd=tmp_path,
    )  # fmt: skip
    assert found.returncode == 0, found.stderr
    assert found.stdout.strip() == str(share / 'config' / 'scenarios' / 'cavitation_onset.yaml')
    from ament_index_python.packages import get_package_share_directory

    node = NodeProcess(
        'colcon-band_rms',
        [str(executable), '--ros-args', '--params-file',
         str(install / 'share' / 'gerotor_ros' / 'config' / 'band_rms.yaml')],
        env,
        tmp_path,
        cwd=tmp_path,
    )  # fmt: skip
    try:
        seen = ros_client.spin_until(lambda: '/gerotor/band_rms' in ros_client.node_names())
        assert seen, node.stderr
        node.assert_alive()
    finally:
        assert node.stop() == 0, node.stderr
    assert Path(get_package_share_directory('ament_index_python')).exists()
    # The whole graph from the install space: gerotor up finds its node executables beside
    # itself (lib/gerotor_ros; a ROS install's interpreter has none beside it), the
    # scenario in the share directory.
    lib = install / 'lib' / 'gerotor_ros'
    beside = subprocess.run(
        [sys.executable, '-c', f'import sys; sys.argv = [{str(lib / "gerotor")!r}]; '
         'from gerotor_ros.ros.bringup import node_executable; print(node_executable("tsa"))'],
        capture_output=True, text=True, env=env, cwd=tmp_path,
    )  # fmt: skip
    assert beside.stdout.strip() == str(lib / 'tsa'), beside.stderr
    up = subprocess.run(
        [str(install / 'lib' / 'gerotor_ros' / 'gerotor'), 'up', 'healthy_700',
         '--duration', '1', '--out', str(tmp_path / 'up')],
        capture_output=True, text=True, env=env, cwd=tmp_path, timeout=180,
    )  # fmt: skip
    assert up.returncode == 0, up.stdout + up.stderr
    assert "'sim_rig': 0" in up.stdout and 'nodes failed' not in up.stdout, up.stdout
    started = (tmp_path / 'up' / 'logs' / 'band_rms.log').read_text()
    assert 'analysing' in started, started
