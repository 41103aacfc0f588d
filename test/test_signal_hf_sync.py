"""Synchronous and random parts of the high band: the indicators behind the alerts.

Signals are built here from their definition (shaft angle -> impacts at fixed angles, bursts
at random times), not by sim_rig or the corpus generator.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import signal as sps

from gerotor_ros.core.signal.hf_sync import MIN_CAVITATION_REVOLUTIONS, high_band_indicators
from gerotor_ros.core.signal.order import AngleClock

FS = 51200.0
TEETH = (36, 31, 24)
LOBES = 4
RATIO = TEETH[0] / TEETH[2]


def _speed_profile(seconds: float, rpm: float, end_rpm: float):
    t = np.arange(int(seconds * FS)) / FS
    speed = rpm + (end_rpm - rpm) * t / seconds  # rpm
    theta = 2 * np.pi * np.cumsum(speed / 60.0) / FS
    return t, theta


def _clock(t, theta) -> AngleClock:
    clock = AngleClock()
    knots = 2 * np.pi * np.arange(1, int(16 * theta[-1] / (2 * np.pi))) / 16  # an encoder
    clock.add(np.interp(knots, theta, t), knots)
    return clock


def _floor(rng, n):
    sos = sps.butter(4, [3200.0, 8000.0], btype='bandpass', fs=FS, output='sos')
    return 0.3 * sps.sosfilt(sos, rng.standard_normal(n))


def _ringing(n):
    t = np.arange(n) / FS
    return np.exp(-0.02 * 2 * np.pi * 4500.0 * t) * np.sin(2 * np.pi * 4500.0 * t)


def _impacts(t, theta, amplitude=5.0):
    """One ringing impact per chamber passage at a fixed angle of the cycle."""
    chamber = theta * RATIO * LOBES / (2 * np.pi)
    out = np.zeros(t.size + 1024)
    ring = _ringing(512)
    for c in range(1, int(chamber[-1])):
        k = int(round(np.interp(c + 0.2, chamber, t) * FS))
        out[k : k + ring.size] += amplitude * ring
    return out[: t.size]


def _bursts(rng, t, theta, amplitude=3.0):
    """Random bursts, at most one per passage, random time within the passage's first half."""
    chamber = theta * RATIO * LOBES / (2 * np.pi)
    out = np.zeros(t.size + 1024)
    window = np.hanning(int(0.0015 * FS))
    for c in range(1, int(chamber[-1])):
        if rng.random() > 0.7:
            continue
        k = int(np.interp(c + rng.uniform(0.0, 0.3), chamber, t) * FS)
        carrier = rng.standard_normal(window.size)
        out[k : k + window.size] += amplitude * rng.lognormal(0.0, 0.5) * window * carrier
    sos = sps.butter(4, [3200.0, 8000.0], btype='bandpass', fs=FS, output='sos')
    return sps.sosfilt(sos, out[: t.size])


def _indicators(x, t, theta):
    clock = _clock(t, theta)
    return high_band_indicators(x, FS, 0.0, clock, RATIO, LOBES, TEETH[2])


@pytest.mark.parametrize('end_rpm', [2000.0, 2600.0])
def test_repeating_impacts_are_impacts_not_cavitation_also_through_a_speed_ramp(end_rpm):
    # 2000 -> 2600 rpm in 0.5 s is 1200 rpm/s: over the frame the housing's 4.5 kHz ringing
    # slides along the shaft angle, but adjacent revolutions still agree.
    rng = np.random.default_rng(1)
    t, theta = _speed_profile(0.5, 2000.0, end_rpm)
    x = _floor(rng, t.size) + _impacts(t, theta)
    values = _indicators(x, t, theta)
    assert values['hf_impact_index'] > 0.08
    assert values['hf_cavitation_index'] < 0.03  # the default alert level is 0.06


def test_random_chamber_locked_bursts_are_cavitation_not_impacts():
    rng = np.random.default_rng(2)
    t, theta = _speed_profile(0.5, 2000.0, 2000.0)
    x = _floor(rng, t.size) + _bursts(rng, t, theta)
    values = _indicators(x, t, theta)
    assert values['hf_cavitation_index'] > 0.1
    assert values['hf_impact_index'] < 0.05
    assert values['hf_sync_fraction'] < 0.1  # the average over revolutions removes them


def test_noise_alone_is_neither_and_every_indicator_is_free_of_the_sensor_gain():
    rng = np.random.default_rng(3)
    t, theta = _speed_profile(0.5, 2000.0, 2000.0)
    x = _floor(rng, t.size)
    values = _indicators(x, t, theta)
    assert values['hf_cavitation_index'] < 0.02
    assert values['hf_impact_index'] < 0.02
    for gain in (0.01, 100.0):
        scaled = _indicators(gain * x, t, theta)
        for key, value in values.items():
            assert scaled[key] == pytest.approx(value, rel=1e-9, abs=1e-12), key


def test_too_few_revolutions_give_no_cavitation_index():
    rng = np.random.default_rng(4)
    t, theta = _speed_profile(0.45, 700.0, 700.0)  # under 8 pump-shaft revolutions
    x = _floor(rng, t.size) + _bursts(rng, t, theta)
    values = _indicators(x, t, theta)
    assert 3 <= values['hf_revs'] < MIN_CAVITATION_REVOLUTIONS
    assert 'hf_cavitation_index' not in values
    assert math.isfinite(values['hf_impact_index'])
