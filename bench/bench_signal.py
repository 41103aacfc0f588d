"""Throughput of the per-block monitoring chain for one 51.2 kHz channel.

Run: ``.venv/bin/python bench/bench_signal.py``. Each figure is the median of repeated runs
after a warm-up run (the first call of a compiled kernel in a process loads it from numba's
cache). Measured in one run:

- the online chain (:class:`ChannelMonitor`: anti-alias FIR, angle resampling and TSA of
  three shafts, gear signals and indicators, band RMS, rms0, envelope, harmonics) fed in
  blocks of 1024 and 4096 samples;
- baseline 1, naive batch recomputation: every 0.32 s, recompute the features of the last
  2 s from scratch with batch functions (scipy PCHIP over all pulses, resampling, TSA, bands);
- baseline 2, a bare numpy chain (filter + linear resampling + FFT + Hilbert) per block, for
  the cost of the arithmetic alone.
"""

from __future__ import annotations

import gerotor_ros  # noqa: F401  (first: one BLAS thread per process, set before numpy loads)

import time

import numpy as np
from scipy import signal as sps
from scipy.interpolate import PchipInterpolator

from gerotor_ros.core.model.profile import SpeedProfile
from gerotor_ros.core.model.params import ModelParams
from gerotor_ros.core.monitoring.chain import AngleSource, ChannelMonitor
from gerotor_ros.core.monitoring.config import MonitorConfig
from gerotor_ros.core.rig.simulated import SimulatedRig
from gerotor_ros.core.rig.sensors import SensorParams
from gerotor_ros.core.signal.bands import Band, band_levels
from gerotor_ros.core.signal.order import detect_pulses, train_shafts
from gerotor_ros.core.signal.spectra import envelope_spectrum
from gerotor_ros.core.signal.tsa import gear_signals

FS = 51200.0


def signal(seconds: float = 8.0) -> np.ndarray:
    rig = SimulatedRig(ModelParams.from_mapping(), SensorParams(), SpeedProfile(1000.0),
                       ['accel_x', 'tach'], 1024, 0)  # fmt: skip
    return np.vstack([rig.next_block().samples for _ in range(int(seconds * FS / 1024))])


def online(data: np.ndarray, block: int) -> float:
    angle = AngleSource(FS)
    mon = ChannelMonitor(FS, MonitorConfig(), angle)
    start = time.process_time()
    for i in range(0, data.shape[0], block):
        angle.add_tach(data[i : i + block, 1])
        mon.add_samples(data[i : i + block, 0])
        mon.tsa_records()
        mon.frames()
    return data.shape[0] / (time.process_time() - start)


def naive(data: np.ndarray, window_s: float = 2.0, hop_s: float = 0.32) -> float:
    win, hop = int(window_s * FS), int(hop_s * FS)
    bands = [Band('rms1', 10, 3000), Band('rms2', 3000, 10000)]
    start = time.process_time()
    for end in range(win, data.shape[0] + 1, hop):
        x, tach = data[end - win : end, 0], data[end - win : end, 1]
        edges = detect_pulses(tach, FS)
        if edges.size < 4:
            continue
        clock = PchipInterpolator(2 * np.pi * np.arange(edges.size), edges)
        xf = sps.filtfilt(*sps.butter(8, 4000, fs=FS), x)
        for shaft, teeth in zip(train_shafts(), (36, 31, 24)):
            per_rev = 2 * np.pi / shaft.ratio
            revs = int((2 * np.pi * (edges.size - 1)) // per_rev)
            theta = np.arange(revs * 1024) * per_rev / 1024
            rows = np.interp(clock(theta) * FS, np.arange(x.size), xf).reshape(revs, 1024)
            gear_signals(rows.mean(axis=0), teeth)
        band_levels(x[-hop:, None], FS, bands)
        envelope_spectrum(x[-hop:], FS, (3000.0, 8000.0))
    return (data.shape[0] - win) / (time.process_time() - start)


def bare(data: np.ndarray, block: int = 1024) -> float:
    sos = sps.butter(4, 4000, fs=FS, output='sos')
    zi = np.zeros((sos.shape[0], 2))
    start = time.process_time()
    for i in range(0, data.shape[0], block):
        y, zi = sps.sosfilt(sos, data[i : i + block, 0], zi=zi)
        pos = np.linspace(0, y.size - 1, 1024)
        r = np.interp(pos, np.arange(y.size), y)
        np.fft.rfft(r)
        sps.hilbert(y)
    return data.shape[0] / (time.process_time() - start)


def median_rate(run, repeats: int = 5) -> float:
    """Return the median of ``repeats`` timed runs after one warm-up (numba cache load)."""
    run()
    return float(np.median([run() for _ in range(repeats)]))


def main() -> None:
    data = signal()
    for block in (1024, 4096):
        rate = median_rate(lambda block=block: online(data, block))
        print(f'online chain, blocks of {block}: {rate / 1e6:5.2f} M samples per CPU s '
              f'({100 * 8 * FS / rate:.1f} % of a core for 8 channels)')  # fmt: skip
    rate = median_rate(lambda: naive(data), 3) / 1e6
    print(f'naive batch recomputation (2 s window, 0.32 s hop): {rate:5.2f} M samples per CPU s')
    rate = median_rate(lambda: bare(data)) / 1e6
    print(f'bare numpy chain (filter, resampling, FFT, Hilbert): {rate:5.2f} M samples/CPU s')


if __name__ == '__main__':
    main()
