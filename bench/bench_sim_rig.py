"""Speed of the simulated rig: real-time factor of model + sensors, and node CPU when paced.

Run: ``.venv/bin/python bench/bench_sim_rig.py``.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import gerotor_ros.ros  # noqa: F401  (environment for the node process)
from gerotor_ros.core.model.profile import SpeedProfile
from gerotor_ros.core.model.params import ModelParams
from gerotor_ros.core.rig.simulated import SimulatedRig
from gerotor_ros.core.rig.sensors import SensorParams
from gerotor_ros.ros.runtime import FAST_DISCOVERY_PROFILE

CHANNELS = ['accel_x', 'accel_y', 'mic', 'tach']


def real_time_factor(rpm: float, seconds: float = 4.0) -> float:
    rig = SimulatedRig(
        ModelParams.from_mapping(), SensorParams(), SpeedProfile(rpm), CHANNELS, 1024, 0
    )
    rig.next_block()
    blocks = int(seconds * 51200 / 1024)
    start = time.process_time()
    for _ in range(blocks):
        rig.next_block()
    return seconds / (time.process_time() - start)


def cpu_of_paced_node(seconds: float = 10.0) -> float:
    """Return the CPU share (of one core) of a sim_rig process paced to real time."""
    env = dict(os.environ, ROS_DOMAIN_ID='201', ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
               FASTDDS_DEFAULT_PROFILES_FILE=str(FAST_DISCOVERY_PROFILE))  # fmt: skip
    exe = Path(sys.executable).parent / 'sim_rig'
    with tempfile.TemporaryDirectory() as tmp:
        argv = [str(exe), '--ros-args', '-p', f'duration_s:={seconds + 3}']
        quiet = subprocess.DEVNULL
        proc = subprocess.Popen(argv, env=env, cwd=tmp, stdout=quiet, stderr=quiet)
        time.sleep(3.0)  # start-up (imports, numba cache load) is not steady-state cost
        ticks = os.sysconf('SC_CLK_TCK')

        def cpu() -> float:
            fields = Path(f'/proc/{proc.pid}/stat').read_text().rsplit(')', 1)[1].split()
            return (int(fields[11]) + int(fields[12])) / ticks

        c0, t0 = cpu(), time.monotonic()
        time.sleep(seconds)
        share = (cpu() - c0) / (time.monotonic() - t0)
        proc.terminate()
        proc.wait()
    return share


def main() -> None:
    for rpm in (700.0, 3000.0):
        print(
            f'{rpm:6.0f} rpm: model + sensors {real_time_factor(rpm):5.1f} x real time '
            '(51.2 kHz x 4 channels)'
        )
    print(f'sim_rig paced to real time: {100 * cpu_of_paced_node():.0f} % of one core')


if __name__ == '__main__':
    main()
