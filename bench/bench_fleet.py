"""Fleet replay: wall time with 1 and 2 Dask workers, memory per worker, cost per hour.

Run: ``.venv/bin/python bench/bench_fleet.py [--bags 40] [--seconds 20]``.

- a fleet of ``--bags`` bags from the corpus generator (test/corpus.py, not sim_rig):
  4 pumps recorded one after another, one of them starts cavitating half-way through its
  bags, another gets backlash impacts in its last ones;
- ``gerotor fleet`` in a child process with a LocalCluster of 1 and then 2 workers, each
  from an empty output (every bag replayed), in the same run; wall time, the peak RSS of
  each worker process (sampled every 0.2 s) against the peak of ``gerotor replay`` of one
  of the bags alone, and a rerun with nothing new (every report current);
- the cost of one hour of a rig recording (4 channels x 51.2 kHz from the simulated rig):
  ``gerotor fleet`` of one bag of ``--rig-seconds`` with 1 worker, from which docs/fleet.md
  estimates what a 32-worker cluster does with 1000 one-hour bags.
"""

from __future__ import annotations

import gerotor_ros  # noqa: F401  (first: one BLAS thread per process, set before numpy loads)

import argparse
import json
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / 'test'))
from bagtools import write_stream_bag  # noqa: E402
from corpus import T0_NS, Case, write_case  # noqa: E402
from proctools import tree_rss_mib  # noqa: E402

BIN = Path(sys.executable).parent
PUMPS = ('P1', 'P2', 'P3', 'P4')


def make_fleet(root: Path, bags: int, seconds: float) -> list[Path]:
    """Write ``bags`` corpus bags, pump by pump, one recording every 6 hours of rig time."""
    paths = []
    per_pump = max(1, bags // len(PUMPS))
    for p, pump in enumerate(PUMPS):
        for k in range(per_pump):
            label = 'healthy'
            if pump == 'P3' and k >= per_pump // 2:
                label = 'cavitation'
            if pump == 'P4' and k >= per_pump - 3:
                label = 'backlash'
            case = Case(label, 900 + 300 * p, seconds=seconds, onset_s=0.5, seed=100 * p + k,
                        t0_ns=T0_NS + k * 6 * 3600 * 10**9)  # fmt: skip
            paths.append(write_case(case, root / f'rig{p % 2}' / f'{pump}_{k:03d}'))
    return paths


def run_fleet(args: list[str]) -> tuple[float, dict[int, float], str]:
    """Run ``gerotor fleet`` in a child; return wall time, peak RSS per process, stderr."""
    start = time.monotonic()
    proc = subprocess.Popen([str(BIN / 'gerotor'), 'fleet', *args],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)  # fmt: skip
    peaks: dict[int, float] = {}
    while proc.poll() is None:
        for pid, mib in tree_rss_mib(proc.pid).items():
            peaks[pid] = max(peaks.get(pid, 0.0), mib)
        time.sleep(0.2)
    err = proc.stderr.read() if proc.stderr else ''
    assert proc.returncode == 0, err
    peaks.pop(proc.pid, None)  # the client; what is left are nannies and workers
    return time.monotonic() - start, peaks, err


def replay_peak(bag: Path, out: Path) -> float:
    """Return the peak RSS of ``gerotor replay`` of one bag (MiB), as the fleet runs it."""
    proc = subprocess.Popen([str(BIN / 'gerotor'), 'replay', str(bag), '--out', str(out),
                             '--jobs', '1'], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)  # fmt: skip
    peak = 0.0
    while proc.poll() is None:
        peak = max(peak, sum(tree_rss_mib(proc.pid).values()))
        time.sleep(0.2)
    assert proc.returncode == 0
    return peak


def rig_bag(path: Path, seconds: float) -> Path:
    """Write ``seconds`` of the simulated rig's 4-channel stream (4 s of blocks, repeated)."""
    from gerotor_ros.core.model.profile import SpeedProfile
    from gerotor_ros.core.model.params import ModelParams
    from gerotor_ros.core.rig.simulated import SimulatedRig
    from gerotor_ros.core.rig.sensors import SensorParams

    names = ['accel_x', 'accel_y', 'mic', 'tach']
    rig = SimulatedRig(
        ModelParams.from_mapping(), SensorParams(), SpeedProfile(1500.0), names, 1024, 0
    )
    blocks = [np.ascontiguousarray(rig.next_block().samples, dtype='<f4') for _ in range(200)]
    fs = rig.stream_info().sample_rate_hz
    stamped = (
        (T0_NS + round(k * 1024 * 1e9 / fs), blocks[k % len(blocks)])
        for k in range(int(seconds * fs / 1024))
    )
    return write_stream_bag(path, rig.stream_info().to_json(), names, stamped, T0_NS)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--bags', type=int, default=40)
    parser.add_argument('--seconds', type=float, default=20.0, help='length of each bag (s)')
    parser.add_argument('--rig-seconds', type=float, default=300.0)
    args = parser.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix='bench_fleet_'))
    bags = make_fleet(tmp / 'fleet', args.bags, args.seconds)
    size = sum(f.stat().st_size for b in bags for f in b.iterdir()) / 2**20
    print(f'fleet: {len(bags)} bags of {args.seconds:g} s ({size:.0f} MiB), {len(PUMPS)} pumps')
    fleet_args = [str(tmp / 'fleet'), '--recursive', '--id-from', r'(P\d+)_']
    # A first, short fleet: the memory of a worker that replayed a few bags only (and the
    # bags read once, so that neither timed run pays for the first read).
    few = [str(b) for b in bags[:4]]
    _, peaks, _ = run_fleet([*few, '--out', str(tmp / 'out_few'), '--workers', '1'])
    print(f'1 worker, {len(few)} bags: peak RSS of the worker processes '
          f'{max(peaks.values()):.0f} MiB')  # fmt: skip
    walls = {}
    for workers in (1, 2):
        out = tmp / f'out{workers}'
        wall, peaks, _ = run_fleet([*fleet_args, '--out', str(out), '--workers', str(workers)])
        walls[workers] = wall
        largest = sorted(peaks.values(), reverse=True)[:workers]
        print(f'{workers} worker(s), {len(bags)} bags: {wall:6.1f} s wall, '
              f'{len(bags) * args.seconds / wall:5.1f}x real time, {wall / len(bags):.2f} s per '
              f'bag; peak RSS of the worker processes {", ".join(f"{m:.0f}" for m in largest)} MiB')  # fmt: skip
    print(f'speed-up 2 workers / 1: {walls[1] / walls[2]:.2f}x')
    single = replay_peak(bags[0], tmp / 'single')
    print(f'gerotor replay of one bag alone: peak RSS {single:.0f} MiB')
    wall, _, err = run_fleet([*fleet_args, '--out', str(tmp / 'out2'), '--workers', '2'])
    print(f'rerun with nothing new: {wall:.1f} s ({err.strip().splitlines()[-1]})')
    summary = json.loads((tmp / 'out2' / 'fleet.json').read_text())
    top = summary['ranking'][0]
    print(
        f'ranking: {[(p["pump_id"], round(p["drift"] or 0, 2), p["feature"]) for p in summary["ranking"]]}'
    )
    print(
        f'  most drifted {top["pump_id"]} ({top["feature"]} {top["change"]}) since {top["since_ns"]}'
    )

    rig = rig_bag(tmp / 'rig' / 'R1_000', args.rig_seconds)
    rig_mib = sum(f.stat().st_size for f in rig.iterdir()) / 2**20
    wall, peaks, _ = run_fleet([str(rig), '--out', str(tmp / 'out_rig'), '--workers', '1'])
    entry = json.loads(next((tmp / 'out_rig' / 'bags').glob('*/fleet-entry.json')).read_text())
    task = next(o for o in json.loads((tmp / 'out_rig' / 'fleet.json').read_text())['outcomes'])
    per_hour = task['seconds'] * 3600 / args.rig_seconds
    print(f'rig bag {args.rig_seconds:g} s, 4 ch x 51.2 kHz ({rig_mib:.0f} MiB): task {task["seconds"]:.1f} s '
          f'({args.rig_seconds / task["seconds"]:.1f}x real time, {rig_mib / task["seconds"]:.0f} MiB/s read), '
          f'{entry["windows"]} windows; fleet command {wall:.1f} s; '
          f'peak RSS of the worker {max(peaks.values()):.0f} MiB')  # fmt: skip
    hours, cluster = 1000, 32
    print(f'estimate: {hours} one-hour bags on {cluster} workers: {hours * per_hour / cluster / 3600:.1f} h '
          f'(per hour of data {per_hour:.0f} s on one worker), reading '
          f'{cluster * rig_mib / task["seconds"]:.0f} MiB/s in all')  # fmt: skip
    shutil.rmtree(tmp)


if __name__ == '__main__':
    main()
