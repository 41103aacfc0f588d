"""Two revisions of the package side by side, in one run: model, chain, replay, node start-up.

Run: ``.venv/bin/python bench/bench_revisions.py [--base REV] [--rounds N]``. The base
revision (default ``aa46b71``, the layout before the restructuring into core/model,
core/rig, core/monitoring, core/diagnosis, sources/ and study/) is checked out into a
temporary git worktree; each measurement runs in a fresh process of this interpreter with
``PYTHONPATH`` set to one tree or the other, the two trees alternating, ``--rounds`` times
each. Printed: the median of each tree and the ratio new / base (above 1 = new is slower).

- ``model``: compiled RK4 at 700 rpm, 51.2 kHz output, 4 substeps, 2 s in 1024-sample
  blocks (multiples of real time, CPU time; the kernel is loaded from numba's cache first);
- ``chain``: the per-channel monitoring chain (order tracking, TSA of three shafts,
  indicators, bands) on 8 s of one simulated 51.2 kHz channel in 1024-sample blocks
  (M samples per CPU second);
- ``replay``: ``gerotor replay`` of a 30 s bag (4 channels x 51.2 kHz, written once with
  rosbags) with ``--model-seconds 0 --jobs 1``, wall seconds of the whole command;
- ``import``: wall seconds of ``import gerotor_ros.nodes.band_rms`` (a node's start-up
  before rclpy spins), a fresh process each time.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

# One snippet for both layouts: the names moved, the objects did not.
IMPORTS = """
try:
    from gerotor_ros.core.model.params import ModelParams
    from gerotor_ros.core.model.profile import SpeedProfile
    from gerotor_ros.core.model.simulator import Simulator
    from gerotor_ros.core.monitoring.chain import AngleSource, ChannelMonitor
    from gerotor_ros.core.monitoring.config import MonitorConfig
    from gerotor_ros.core.rig.sensors import SensorParams
    from gerotor_ros.core.rig.simulated import SimulatedRig
except ImportError:
    from gerotor_ros.core.model_params import ModelParams
    from gerotor_ros.core.model import SpeedProfile, Simulator
    from gerotor_ros.core.monitor import AngleSource, ChannelMonitor
    from gerotor_ros.core.monitor_config import MonitorConfig
    from gerotor_ros.core.sensors import SensorParams
    from gerotor_ros.core.rig import SimulatedRig
"""

MODEL = (
    IMPORTS
    + """
import time
sim = Simulator(ModelParams.from_mapping(), SpeedProfile(700.0), 51200.0, 4)
sim.run(1024)
start = time.process_time()
for _ in range(100):
    sim.run(1024)
print(100 * 1024 / 51200.0 / (time.process_time() - start))
"""
)

CHAIN = (
    IMPORTS
    + """
import time
import numpy as np
rig = SimulatedRig(ModelParams.from_mapping(), SensorParams(), SpeedProfile(1500.0),
                   ['accel_x', 'tach'], 1024, 0)
blocks = [rig.next_block().samples for _ in range(400)]
def run():
    angle = AngleSource(51200.0)
    monitor = ChannelMonitor(51200.0, MonitorConfig(), angle)
    start = time.process_time()
    for b in blocks:
        angle.add_tach(b[:, 1])
        monitor.add_samples(b[:, 0])
        monitor.tsa_records()
        monitor.frames()
    return time.process_time() - start
run()  # the kernels load from numba's cache
print(400 * 1024 / run() / 1e6)
"""
)

BAG = (
    IMPORTS
    + """
import sys
from pathlib import Path
import numpy as np
sys.path.insert(0, sys.argv[2])
from bagtools import write_stream_bag
names = ['accel_x', 'accel_y', 'mic', 'tach']
rig = SimulatedRig(ModelParams.from_mapping(), SensorParams(), SpeedProfile(1000.0), names,
                   1024, 0)
blocks = [np.ascontiguousarray(rig.next_block().samples, dtype='<f4') for _ in range(200)]
t0 = 1_700_000_000 * 10**9
stamped = ((t0 + round(k * 1024 * 1e9 / 51200.0), blocks[k % 200]) for k in range(1500))
write_stream_bag(Path(sys.argv[1]), rig.stream_info().to_json(), names, stamped, t0)
"""
)


def _python(tree: Path, code: str, *args: str) -> str:
    env = dict(os.environ, PYTHONPATH=str(tree))
    return subprocess.run(
        [sys.executable, '-c', code, *args], env=env, cwd=tree, check=True,
        capture_output=True, text=True,
    ).stdout  # fmt: skip


def _wall(tree: Path, code: str, *args: str) -> float:
    start = time.monotonic()
    _python(tree, code, *args)
    return time.monotonic() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--base', default='aa46b71', help='base revision (git)')
    parser.add_argument('--rounds', type=int, default=5, help='runs of each tree')
    args = parser.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix='gerotor_revisions_'))
    base = tmp / 'base'
    subprocess.run(['git', 'worktree', 'add', '--detach', str(base), args.base], cwd=ROOT,
                   check=True, capture_output=True)  # fmt: skip
    try:
        trees = {'base': base, 'new': ROOT}
        for tree in trees.values():  # compile the kernels into each tree's numba cache
            _python(tree, 'import gerotor_ros.warmup as w; w.main()')
        bag = tmp / 'bag30'
        _python(ROOT, BAG, str(bag), str(ROOT / 'test'))
        replay = 'import sys; from gerotor_ros.cli import main; sys.exit(main())'
        figures: dict[str, dict[str, list[float]]] = {}
        for _ in range(args.rounds):
            for name, tree in trees.items():
                row = figures.setdefault(name, {})
                row.setdefault('model', []).append(float(_python(tree, MODEL)))
                row.setdefault('chain', []).append(float(_python(tree, CHAIN)))
                row.setdefault('replay', []).append(
                    _wall(
                        tree,
                        replay,
                        'replay',
                        str(bag),
                        '--out',
                        str(tmp / f'rep_{name}'),
                        '--model-seconds',
                        '0',
                        '--jobs',
                        '1',
                    )  # fmt: skip
                )
                row.setdefault('import', []).append(
                    _wall(tree, 'import gerotor_ros.nodes.band_rms')
                )
        units = {'model': 'x real time', 'chain': 'M samples/CPU s', 'replay': 's wall',
                 'import': 's wall'}  # fmt: skip
        print(f'base {args.base} vs new (working tree), {args.rounds} rounds, medians:')
        for key, unit in units.items():
            b = statistics.median(figures['base'][key])
            n = statistics.median(figures['new'][key])
            slower = n / b if unit.startswith('s') else b / n
            print(
                f'  {key:7s} base {b:8.3f}  new {n:8.3f}  {unit:16s} new/base cost {slower:5.2f}'
            )
        reports = [json.loads((tmp / f'rep_{k}' / 'report.json').read_text()) for k in trees]
        same = reports[0]['alerts'] == reports[1]['alerts']
        print(f'  replay alerts equal in both trees: {same}')
    finally:
        subprocess.run(['git', 'worktree', 'remove', '--force', str(base)], cwd=ROOT,
                       capture_output=True)  # fmt: skip


if __name__ == '__main__':
    main()
