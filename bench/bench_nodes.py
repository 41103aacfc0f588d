"""CPU per node, latency from frame stamp to features, and memory over a run.

Run: ``.venv/bin/python bench/bench_nodes.py [--seconds 30]``. Two configurations:

- 4 channels: ``sim_rig`` (accel_x, accel_y, mic, tach) feeding band_rms, tsa (3 channels) and
  detector, paced to real time;
- 8 channels: a replay publisher in this process sends 7 vibration channels + tach at
  51.2 kHz (blocks recorded from sim_rig's chain) to the same monitors (tsa on 7 channels).

CPU and resident memory come from /proc of each node process; latency is the arrival time of
``monitor/accel_x`` minus the stamp of the frame's last sample (frames are 0.32 s long).
"""

from __future__ import annotations

import gerotor_ros  # noqa: F401  (first: one BLAS thread per process, set before numpy loads)

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

import gerotor_ros.ros  # noqa: F401
from gerotor_ros.ros.runtime import FAST_DISCOVERY_PROFILE

BIN = Path(sys.executable).parent
CONFIG = Path(__file__).resolve().parents[1] / 'config'
TICKS = os.sysconf('SC_CLK_TCK')
PAGE = os.sysconf('SC_PAGE_SIZE')


def proc_stats(pid: int) -> tuple[float, float]:
    """Return (CPU seconds, resident MiB) of a process."""
    fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    cpu = (int(fields[11]) + int(fields[12])) / TICKS
    rss = int(fields[21]) * PAGE / 2**20
    return cpu, rss


COMPOSED = False
"""``--composed``: the three monitors as one ``monitors`` process instead of three."""
PROFILE: set[str] = set()
"""Nodes to run under cProfile (``--profile NODE``), stats written to ``/tmp/<node>-<n>ch.prof``."""


def steal_ticks() -> int:
    """Return the machine's stolen CPU time so far (clock ticks, all cores), from /proc/stat."""
    return int(Path('/proc/stat').read_text().split('\n', 1)[0].split()[8])


def calibration() -> float:
    """Return a fixed numpy workload's rate (FFT + FIR of 16384 samples per second of CPU).

    Printed with each configuration: the same code measures up to a third apart on this
    shared machine from one minute to the next, and this shows the machine's speed then.
    """
    x = np.random.default_rng(0).standard_normal(16384)
    taps = np.ones(157) / 157
    start = time.process_time()
    n = 0
    while time.process_time() - start < 1.0:
        np.fft.rfft(x)
        np.convolve(x, taps, mode='valid')
        n += 1
    return n / (time.process_time() - start)


def start(name: str, args: list[str], env: dict[str, str], cwd: str) -> subprocess.Popen[bytes]:
    argv = [str(BIN / name), '--ros-args', '--params-file', str(CONFIG / f'{name}.yaml'), *args]
    if name in PROFILE:
        out = f'/tmp/{name}-{env["ROS_DOMAIN_ID"]}.prof'
        argv = [sys.executable, '-m', 'cProfile', '-o', out, *argv]
    return subprocess.Popen(
        argv, env=env, cwd=cwd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
    )


def run(channels: int, seconds: float, block: int = 1024) -> float:
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from sensor_msgs.msg import JointState, PointCloud2
    from std_msgs.msg import String

    from gerotor_ros.core.stream import ChannelInfo, StreamInfo
    from gerotor_ros.ros import qos
    from gerotor_ros.ros.frames import frames_message, info_message
    from gerotor_ros.core.stream import stamp_to_ns

    env = dict(os.environ, ROS_DOMAIN_ID=str(210 + channels), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
               FASTDDS_DEFAULT_PROFILES_FILE=str(FAST_DISCOVERY_PROFILE))  # fmt: skip
    os.environ.update(env)
    tmp = tempfile.mkdtemp()
    vib = (
        ['accel_x', 'accel_y', 'mic']
        if channels == 4
        else [f'accel_{k}' for k in 'xyz'] + [f'ch{k}' for k in range(4)]
    )
    vib[0] = 'accel_x'
    channels_arg = ['-p', f'channels:=[{",".join(vib)}]']
    if COMPOSED:
        # One process: the params files of the three nodes, channels set for tsa only.
        files = [a for n in ('band_rms', 'tsa', 'detector')
                 for a in ('--params-file', str(CONFIG / f'{n}.yaml'))]  # fmt: skip
        # A -p on the command line would reach all three nodes: tsa's channels via a file.
        extra = Path(tmp) / 'tsa_channels.yaml'
        extra.write_text(f'/**/tsa:\n  ros__parameters:\n    channels: [{", ".join(vib)}]\n')
        argv = [str(BIN / 'monitors'), '--ros-args', *files, '--params-file', str(extra)]
        procs = {'monitors': subprocess.Popen(argv, env=env, cwd=tmp, stdout=subprocess.DEVNULL,
                                              stderr=subprocess.DEVNULL)}  # fmt: skip
    else:
        procs = {
            'band_rms': start('band_rms', [], env, tmp),
            'tsa': start('tsa', channels_arg, env, tmp),
            'detector': start('detector', [], env, tmp),
        }
    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node('bench', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    latencies: list[float] = []

    def on_monitor(msg: JointState) -> None:
        now = node.get_clock().now().nanoseconds
        latencies.append((now - stamp_to_ns(msg.header.stamp)) * 1e-9 - 0.32)

    node.create_subscription(JointState, '/gerotor/monitor/accel_x', on_monitor, qos.STREAM)
    time.sleep(3.0)  # node start-up
    replay = None
    if channels == 4:
        procs['sim_rig'] = start(
            'sim_rig', ['-p', f'duration_s:={seconds + 5}', '-p', f'block_size:={block}'], env, tmp
        )
    else:
        from gerotor_ros.core.model.profile import SpeedProfile
        from gerotor_ros.core.model.params import ModelParams
        from gerotor_ros.core.rig.simulated import SimulatedRig
        from gerotor_ros.core.rig.sensors import SensorParams

        rig = SimulatedRig(ModelParams.from_mapping(), SensorParams(), SpeedProfile(700.0),
                           ['accel_x', 'accel_y', 'mic', 'tach'], block, 0)  # fmt: skip
        blocks = [rig.next_block().samples for _ in range(200 * 1024 // block)]
        names = vib + ['tach']
        info = StreamInfo(
            51200.0,
            block,
            tuple(ChannelInfo(n, 'm/s^2') for n in vib) + (ChannelInfo('tach', 'V'),),
            'file',
        )
        info_pub = node.create_publisher(String, '/gerotor/daq/info', qos.LATCHED)
        frames_pub = node.create_publisher(PointCloud2, '/gerotor/daq/frames', qos.STREAM)
        info_pub.publish(info_message(info))
        replay = {'k': 0, 't0': None}

        def tick() -> None:
            if replay['t0'] is None:
                replay['t0'] = time.monotonic()
                replay['ns0'] = node.get_clock().now().nanoseconds
            due = int((time.monotonic() - replay['t0']) * 51200 / block) + 1
            while replay['k'] < due:
                k = replay['k']
                b = blocks[k % len(blocks)]
                data = np.column_stack(
                    [b[:, 0]] + [b[:, i % 3] for i in range(1, len(vib))] + [b[:, 3]]
                )
                # Blocks repeat after 4 s; stamps keep counting so the stream stays contiguous.
                frames_pub.publish(
                    frames_message(
                        data, names, replay['ns0'] + round(k * block * 1e9 / 51200), 'bench'
                    )
                )
                replay['k'] += 1

        node.create_timer(0.005, tick)
    t_end = time.monotonic() + seconds
    marks = {}
    while time.monotonic() < t_end:
        executor.spin_once(timeout_sec=0.01)
        elapsed = seconds - (t_end - time.monotonic())
        if 'a' not in marks and elapsed > 5.0:
            marks['a'] = (time.monotonic(), {n: proc_stats(p.pid) for n, p in procs.items()})
            marks['steal'] = steal_ticks()
    marks['b'] = (time.monotonic(), {n: proc_stats(p.pid) for n, p in procs.items()})
    steal = (steal_ticks() - marks['steal']) / TICKS / (marks['b'][0] - marks['a'][0])
    (ta, a), (tb, b) = marks['a'], marks['b']
    print(f'\n{channels} channels x 51.2 kHz, blocks of {block}, {tb - ta:.0f} s measured:')
    total = 0.0
    for name in procs:
        share = (b[name][0] - a[name][0]) / (tb - ta)
        if name != 'sim_rig':
            total += share
        print(
            f'  {name:9s} CPU {100 * share:5.1f} % of a core, RSS {a[name][1]:6.1f} -> {b[name][1]:6.1f} MiB'
        )
    print(f'  monitors together: {100 * total:.1f} % of a core '
          f'(CPU stolen by the hypervisor meanwhile: {100 * steal:.1f} % of a core)')  # fmt: skip
    lat = np.asarray(latencies[5:])
    if lat.size:
        print(f'  latency frame end -> features: median {1e3 * np.median(lat):.0f} ms, '
              f'95 % {1e3 * np.percentile(lat, 95):.0f} ms (block {1e3 * block / 51200:.0f} ms, '
              'one rev at 700 rpm 86 ms)')  # fmt: skip
    for p in procs.values():
        p.terminate()
        p.wait()
    executor.shutdown()
    node.destroy_node()
    context.try_shutdown()
    return total


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument('--seconds', type=float, default=30.0)
    parser.add_argument('--channels', type=int, nargs='*', default=[4, 8], choices=[4, 8])
    parser.add_argument('--blocks', type=int, nargs='*', default=[1024, 2048],
                        help='DAQ block sizes (samples per daq/frames message)')  # fmt: skip
    parser.add_argument('--profile', action='append', default=[], metavar='NODE',
                        help='run NODE under cProfile (figures then include its overhead)')  # fmt: skip
    parser.add_argument('--repeat', type=int, default=1, help='runs per configuration')
    parser.add_argument('--composed', action='store_true',
                        help='run the monitors composed in one process (the monitors executable)')  # fmt: skip
    args = parser.parse_args()
    PROFILE.update(args.profile)
    global COMPOSED
    COMPOSED = args.composed
    for block in args.blocks:
        for channels in args.channels:
            totals = []
            for _ in range(args.repeat):
                print(f'\ncalibration: {calibration():.0f} FFT+FIR per CPU s')
                totals.append(run(channels, args.seconds, block))
            if args.repeat > 1:
                print(f'\n{channels} ch, blocks of {block}: monitors together, median of '
                      f'{args.repeat}: {100 * float(np.median(totals)):.1f} % of a core '
                      f'(runs: {", ".join(f"{100 * t:.1f}" for t in totals)})')  # fmt: skip


if __name__ == '__main__':
    main()
