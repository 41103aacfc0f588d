"""Recorder CPU at the rated stream, and replay speed and peak memory against bag length.

Run: ``.venv/bin/python bench/bench_bag.py``.

- recorder: sim_rig (4 channels x 51.2 kHz + encoder at 500 Hz + truth) and the recorder as
  separate processes for 20 s; recorder CPU from /proc;
- replay: bags of 60 s, 240 s and one hour (4 channels, written with rosbags from simulated blocks)
  replayed by ``gerotor replay --model-seconds 0 --jobs N`` (N = 1 and 2) in a child
  process; wall time and the peak of the summed RSS of its processes (sampled every 0.2 s).
  Memory that does not grow with length means the bag is streamed.
"""

from __future__ import annotations

import gerotor_ros  # noqa: F401  (first: one BLAS thread per process, set before numpy loads)

import argparse
import json
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from gerotor_ros.core.model.profile import SpeedProfile
from gerotor_ros.core.model.params import ModelParams
from gerotor_ros.core.rig.simulated import SimulatedRig
from gerotor_ros.core.rig.sensors import SensorParams
from gerotor_ros.ros.runtime import FAST_DISCOVERY_PROFILE

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / 'test'))
from bagtools import write_stream_bag  # noqa: E402
from proctools import tree_rss_mib  # noqa: E402

BIN = Path(sys.executable).parent
CONFIG = Path(__file__).resolve().parents[1] / 'config'
FS, BLOCK = 51200.0, 1024
NAMES = ['accel_x', 'accel_y', 'mic', 'tach']


def write_bag(path: Path, seconds: float, blocks: list[np.ndarray], info_json: str) -> None:
    """Write ``seconds`` of the (repeated) blocks as a contract bag, with rosbags only."""
    t0 = 1_700_000_000 * 10**9
    stamped = (
        (t0 + round(k * BLOCK * 1e9 / FS), blocks[k % len(blocks)])
        for k in range(int(seconds * FS / BLOCK))
    )
    write_stream_bag(path, info_json, NAMES, stamped, t0)


def replay_bench(lengths: tuple[float, ...] = (60.0, 240.0), jobs: tuple[int, ...] = (2,)) -> None:
    rig = SimulatedRig(
        ModelParams.from_mapping(), SensorParams(), SpeedProfile(1000.0), NAMES, BLOCK, 0
    )
    # 4 s of blocks, a whole number of input revolutions (1000 rpm: 16.67 rev/s) is not needed:
    # repeated blocks only make the signal periodic at 4 s, which the pipeline does not mind.
    blocks = [np.ascontiguousarray(rig.next_block().samples, dtype='<f4') for _ in range(200)]
    info = rig.stream_info().to_json()
    tmp = Path(tempfile.mkdtemp())
    for seconds in lengths:
        bag = tmp / f'bag_{int(seconds)}'
        write_bag(bag, seconds, blocks, info)
        size = sum(f.stat().st_size for f in bag.iterdir()) / 2**20
        for n in jobs:
            before = resource.getrusage(resource.RUSAGE_CHILDREN)
            start = time.monotonic()
            proc = subprocess.Popen([str(BIN / 'gerotor'), 'replay', str(bag), '--out', str(tmp / 'rep'),
                                     '--model-seconds', '0', '--jobs', str(n)],
                                    stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)  # fmt: skip
            peak = 0.0
            while proc.poll() is None:
                peak = max(peak, sum(tree_rss_mib(proc.pid).values()))
                time.sleep(0.2)
            wall = time.monotonic() - start
            err = proc.stderr.read().decode() if proc.stderr else ''
            after = resource.getrusage(resource.RUSAGE_CHILDREN)
            assert proc.returncode == 0, err
            cpu = (after.ru_utime + after.ru_stime) - (before.ru_utime + before.ru_stime)
            print(f'replay {seconds:5.0f} s bag ({size:5.0f} MiB), --jobs {n}: {wall:5.1f} s wall, '
                  f'{seconds / wall:5.1f}x real time, {cpu:5.1f} CPU s, '
                  f'peak RSS of all its processes {peak:5.0f} MiB')  # fmt: skip
        shutil.rmtree(bag)
    report = json.loads((tmp / 'rep' / 'report.json').read_text())
    print(
        f'  (last report: {report["stream"]["blocks"]} blocks, channels {list(report["channels"])})'
    )


def recorder_bench(seconds: float = 20.0) -> None:
    env = dict(os.environ, ROS_DOMAIN_ID='220', ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
               FASTDDS_DEFAULT_PROFILES_FILE=str(FAST_DISCOVERY_PROFILE))  # fmt: skip
    tmp = tempfile.mkdtemp()
    rec = subprocess.Popen([str(BIN / 'recorder'), '--ros-args', '-p', f'output:={tmp}/bag'], env=env, cwd=tmp,
                           stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)  # fmt: skip
    time.sleep(3.0)
    src = subprocess.Popen([str(BIN / 'sim_rig'), '--ros-args', '-p', f'duration_s:={seconds + 4}'], env=env,
                           cwd=tmp, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)  # fmt: skip
    time.sleep(4.0)
    ticks = os.sysconf('SC_CLK_TCK')

    def cpu(pid: int) -> float:
        f = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
        return (int(f[11]) + int(f[12])) / ticks

    c0, t0 = cpu(rec.pid), time.monotonic()
    time.sleep(seconds)
    share = (cpu(rec.pid) - c0) / (time.monotonic() - t0)
    src.wait()
    rec.send_signal(2)
    _, err = rec.communicate(timeout=20)
    print(f'recorder at 4 x 51.2 kHz + encoder 500 Hz + truth: {100 * share:.1f} % of a core')
    print('  ' + err.decode().strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument('--replay-seconds', type=float, nargs='*', default=[60.0, 240.0, 3600.0],
                        help='lengths of the replayed bags (3600 s writes a 2.8 GiB bag)')  # fmt: skip
    parser.add_argument('--no-recorder', action='store_true', help='skip the recorder bench')
    parser.add_argument('--jobs', type=int, nargs='*', default=[1, 2],
                        help='gerotor replay --jobs values to measure on each bag')  # fmt: skip
    args = parser.parse_args()
    if not args.no_recorder:
        recorder_bench()
    replay_bench(tuple(args.replay_seconds), tuple(args.jobs))


if __name__ == '__main__':
    main()
