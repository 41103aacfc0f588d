"""Soak: a long simulated run through ``gerotor up --record``: nothing lost, memory flat.

Run: ``.venv/bin/python bench/bench_soak.py [--seconds 3600] [--rate-factor 10]
[--composed]``. The rig (4 channels x 51.2 kHz: accel_x, accel_y, mic, tach) runs
``healthy_700`` for ``--seconds`` of simulated time at ``--rate-factor`` times real time;
every 10 s of wall time the resident memory of each node is sampled from /proc. At the end
the bag is counted: every block the rig published must be in it (no gap, no missed block),
and the memory of each node over the second half of the run must not grow.
"""

from __future__ import annotations

import gerotor_ros  # noqa: F401  (first: one BLAS thread per process, set before numpy loads)

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import gerotor_ros.ros  # noqa: F401
from gerotor_ros.bag.info import bag_info
from gerotor_ros.executables import MONITOR_NODES
from gerotor_ros.ros.runtime import FAST_DISCOVERY_PROFILE

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / 'test'))
from proctools import node_pid  # noqa: E402

BIN = Path(sys.executable).parent
PAGE = os.sysconf('SC_PAGE_SIZE')
NODES = ('sim_rig', *MONITOR_NODES, 'monitors', 'recorder')


def node_pids(domain: str) -> dict[str, int]:
    """Return node name -> pid of the processes started with ROS_DOMAIN_ID ``domain``."""
    return {n: pid for n in NODES if (pid := node_pid(n, domain)) is not None}


def rss_mib(pid: int) -> float:
    """Return the resident memory (MiB) of a process (NaN once it is gone)."""
    try:
        pages = int(Path(f'/proc/{pid}/statm').read_text().split()[1])
    except (OSError, IndexError):
        return float('nan')
    return pages * PAGE / 2**20


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument('--seconds', type=float, default=3600.0, help='simulated seconds')
    parser.add_argument('--rate-factor', type=float, default=10.0)
    parser.add_argument('--composed', action='store_true')
    parser.add_argument('--keep', action='store_true', help='keep the bag')
    args = parser.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix='soak'))
    domain = str(150 + os.getpid() % 50)
    env = {
        **os.environ,
        'ROS_DOMAIN_ID': domain,
        'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST',
        'FASTDDS_DEFAULT_PROFILES_FILE': str(FAST_DISCOVERY_PROFILE),
    }
    bag = tmp / 'bag'
    argv = [str(BIN / 'gerotor'), 'up', 'healthy_700', '--duration', str(args.seconds),
            '--rate-factor', str(args.rate_factor), '--out', str(tmp / 'up'),
            '--record', str(bag), *(['--composed'] if args.composed else [])]  # fmt: skip
    start = time.monotonic()
    log = (tmp / 'up.log').open('wb')
    proc = subprocess.Popen(argv, env=env, stdout=log, stderr=subprocess.STDOUT)
    samples: dict[str, list[tuple[float, float]]] = {}
    while proc.poll() is None:
        time.sleep(10.0)
        now = time.monotonic() - start
        for node, pid in node_pids(domain).items():
            samples.setdefault(node, []).append((now, rss_mib(pid)))
    wall = time.monotonic() - start
    log.close()
    text = (tmp / 'up.log').read_text(errors='replace')
    tail = [line for line in text.splitlines() if 'exit codes' in line or 'failed' in line]
    print(f'gerotor up exit code {proc.returncode} after {wall:.0f} s wall ({tail[-1:]})')
    info = bag_info(bag)
    published = round(args.seconds * 51200 / 1024)
    frames = info['topics'].get('/gerotor/daq/frames', {}).get('count', 0)
    size = sum(f.stat().st_size for f in bag.rglob('*') if f.is_file()) / 2**30
    print(
        f'{args.seconds:g} s simulated at {args.rate_factor:g}x ({wall:.0f} s wall): '
        f'{frames} of {published} blocks in the bag ({published - frames} lost), '
        f'gaps {len(info["gaps"])}, bag {size:.2f} GiB'
    )
    print('\n| node | RSS first | RSS at half | RSS last | growth over the second half |')
    print('|---|---|---|---|---|')
    for node, series in sorted(samples.items()):
        values = [m for _, m in series if m == m]
        if len(values) < 3:
            continue
        half = values[len(values) // 2]
        print(
            f'| {node} | {values[0]:.0f} MiB | {half:.0f} MiB | {values[-1]:.0f} MiB | '
            f'{values[-1] - half:+.0f} MiB |'
        )
    if not args.keep:
        shutil.rmtree(tmp)
    else:
        print(f'bag kept: {bag}')


if __name__ == '__main__':
    main()
