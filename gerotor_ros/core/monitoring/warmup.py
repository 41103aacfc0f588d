"""Compile (or load from numba's cache) every kernel of the monitoring chain, up front.

The first call of a numba kernel compiles it: 10-40 s with an empty cache. A node that
compiled on its first block would stop reading its subscription for that long. The
``tsa`` node therefore runs :func:`warm_up` before it subscribes, and ``scripts/bootstrap``
runs it once after installing (``python -m gerotor_ros.warmup``), so that even the first
run on a fresh clone loads compiled code from the cache.
"""

from __future__ import annotations

import time

import numpy as np

from gerotor_ros.core.stream import ChannelInfo, StreamInfo

WARM_UP_SPEED_RPM = 3000.0
"""Input speed of the synthetic stream: revolutions complete fast, so every kernel runs."""


def warm_up(fs: float = 51200.0, seconds: float = 0.5) -> float:
    """Run a short synthetic tach + vibration stream through the tsa processor.

    The blocks are interleaved float32 like ``daq/frames``, so the kernels are compiled for
    the array types and layouts the live stream gives them. Returns the seconds it took.
    """
    from gerotor_ros.core.monitoring.config import MonitoringParams
    from gerotor_ros.core.monitoring.tsa_processor import TsaProcessor

    start = time.perf_counter()
    params = dict(MonitoringParams().tsa)
    params.update(channels=['accel_x'], tsa_revs=1, frame_s=0.1, angle_source='tach')
    info = StreamInfo(fs, 1024, (ChannelInfo('accel_x', 'm/s^2'), ChannelInfo('tach', 'V')), 'sim')
    processor = TsaProcessor(params, info)
    n = int(seconds * fs)
    t = np.arange(n) / fs
    rev = (t * WARM_UP_SPEED_RPM / 60) % 1.0
    tach = np.where(rev < 0.03, 5.0, 0.0)
    accel = np.sin(2 * np.pi * 36 * WARM_UP_SPEED_RPM / 60 * t) + 0.1 * np.sin(2e4 * t)
    stream = np.column_stack([accel, tach]).astype('<f4')
    for k in range(0, n - 1023, 1024):
        processor.add_block(k, stream[k : k + 1024])
    return time.perf_counter() - start


if __name__ == '__main__':
    print(f'monitoring kernels ready in {warm_up():.1f} s')
