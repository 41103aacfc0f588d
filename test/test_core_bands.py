"""Band RMS (Parseval) and A-weighting against analytic values and IEC 61672-1."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import signal as sps

from gerotor_ros.core.errors import SignalError
from gerotor_ros.core.signal.bands import (
    Band,
    BandRmsTracker,
    band_levels,
    hann_power_from_rfft,
    power_spectrum,
    spl_db,
)
from gerotor_ros.core.signal.weighting import a_weighting_db

FS = 51200.0

# IEC 61672-1:2013 Table 3, A-weighting (dB) at the nominal frequencies.
IEC_A = {
    10: -70.4, 12.5: -63.4, 16: -56.7, 20: -50.5, 25: -44.7, 31.5: -39.4, 40: -34.6,
    50: -30.2, 63: -26.2, 80: -22.5, 100: -19.1, 125: -16.1, 160: -13.4, 200: -10.9,
    250: -8.6, 315: -6.6, 400: -4.8, 500: -3.2, 630: -1.9, 800: -0.8, 1000: 0.0,
    1250: 0.6, 1600: 1.0, 2000: 1.2, 2500: 1.3, 3150: 1.2, 4000: 1.0, 5000: 0.5,
    6300: -0.1, 8000: -1.1, 10000: -2.5, 12500: -4.3, 16000: -6.6, 20000: -9.3,
}  # fmt: skip


@pytest.mark.parametrize(('f', 'expected'), sorted(IEC_A.items()))
def test_a_weighting_matches_the_iec_61672_table_within_0_1_db(f, expected):
    # The standard labels rows by nominal frequency but computes them at the exact
    # base-ten frequency 1000 * 10**(n/10) and rounds to 0.1 dB (at nominal 12.5 Hz the
    # formula gives -63.58 dB, at the exact 12.59 Hz -63.40 dB).
    n = round(10 * np.log10(f / 1000.0))
    exact = 1000.0 * 10 ** (n / 10)
    assert a_weighting_db(exact) == pytest.approx(expected, abs=0.1)


def test_a_weighting_agrees_with_the_analogue_prototype_via_scipy():
    # Independent: the A-weighting zeros/poles as an analogue filter, evaluated by scipy.
    p = 2 * np.pi * np.array([20.598997, 20.598997, 107.65265, 737.86223, 12194.217, 12194.217])
    z = np.zeros(4)
    f = np.logspace(1, 4.3, 50)
    _, h = sps.freqs_zpk(z, -p, 1.0, worN=2 * np.pi * f)
    _, h1k = sps.freqs_zpk(z, -p, 1.0, worN=[2 * np.pi * 1000.0])
    assert np.allclose(a_weighting_db(f), 20 * np.log10(np.abs(h / h1k[0])), atol=1e-3)


def test_rectangular_window_band_power_is_exactly_the_time_domain_mean_square():
    rng = np.random.default_rng(1)
    x = rng.standard_normal((4096, 2))
    freqs, power = power_spectrum(x, FS, 'rect')
    assert np.allclose(power.sum(axis=0), np.mean(x**2, axis=0), rtol=1e-12)
    levels = band_levels(x, FS, [Band('lo', 0, 3000), Band('hi', 3000, np.inf)], window='rect')
    v = levels.values
    assert np.allclose(v['lo'] ** 2 + v['hi'] ** 2, v['overall'] ** 2, rtol=1e-12)
    assert np.allclose(v['overall'], np.sqrt(np.mean(x**2, axis=0)), rtol=1e-12)


def test_hann_band_power_agrees_with_scipy_periodogram():
    rng = np.random.default_rng(2)
    x = rng.standard_normal(8192)
    freqs, power = power_spectrum(x, FS, 'hann')
    f_ref, psd = sps.periodogram(x, FS, window='hann', scaling='density', detrend=False)
    df = FS / x.size
    assert np.allclose(freqs, f_ref)
    assert np.allclose(power, psd * df, rtol=1e-10)


@pytest.mark.parametrize('n', [2, 3, 16, 1001, 16384])
def test_hann_power_from_the_plain_fft_equals_the_windowed_periodogram(n):
    # The frequency-domain Hann (3-tap circular convolution) against scipy's time-domain window.
    rng = np.random.default_rng(n)
    x = rng.standard_normal(n) + 0.7
    _, psd = sps.periodogram(x, FS, window='hann', scaling='density', detrend=False)
    power = hann_power_from_rfft(np.fft.rfft(x), n)
    assert np.allclose(power, psd * FS / n, rtol=1e-9, atol=1e-15)


@pytest.mark.parametrize('window', ['hann', 'rect'])
def test_rms_of_a_bin_centred_sine_is_amplitude_over_root_two(window):
    n = 8192
    t = np.arange(n) / FS
    x = 3.0 * np.sin(2 * np.pi * 50 * FS / n * t + 0.3)
    levels = band_levels(x[:, None], FS, [Band('b', 250, 350)], window=window)
    assert levels.values['b'][0] == pytest.approx(3.0 / np.sqrt(2), rel=1e-9)


def test_dba_of_a_one_pascal_rms_1khz_tone_is_94_db():
    n = 51200
    t = np.arange(n) / FS
    x = np.sqrt(2) * np.sin(2 * np.pi * 1000 * t)
    levels = band_levels(x[:, None], FS, [], window='hann', a_weighted=True)
    assert levels.values['dba'][0] == pytest.approx(20 * np.log10(1 / 20e-6), abs=1e-3)
    assert spl_db(1.0) == pytest.approx(93.9794, abs=1e-4)


@pytest.mark.parametrize('seed', [0, 1, 2])
def test_tracker_in_random_blocks_gives_the_batch_frames(seed):
    rng = np.random.default_rng(seed)
    x = rng.standard_normal((20000, 2))
    bands = [Band('rms1', 0, 3000), Band('rms2', 3000, np.inf)]
    tracker = BandRmsTracker(FS, 2, 2048, 1000, bands, a_weighted=True)
    frames = []
    i = 0
    while i < x.shape[0]:
        n = int(rng.integers(1, 3000))
        frames += tracker.update(x[i : i + n])
        i += n
    starts = list(range(0, 20000 - 2048 + 1, 1000))
    assert [f.start_index for f in frames] == starts
    for frame in frames:
        batch = band_levels(
            x[frame.start_index : frame.start_index + 2048], FS, bands, a_weighted=True
        )
        for key, value in batch.values.items():
            assert np.allclose(frame.values[key], value, rtol=1e-12)


def test_tracker_rejects_nan_without_changing_its_state():
    tracker = BandRmsTracker(FS, 1, 64, 64, [])
    tracker.update(np.ones((10, 1)))
    bad = np.ones((10, 1))
    bad[3] = np.nan
    with pytest.raises(SignalError, match='1 NaN/inf'):
        tracker.update(bad)
    assert tracker.next_index == 10


@pytest.mark.parametrize(
    ('kwargs', 'message'),
    [
        ({'frame_length': 1}, 'frame_length must be at least 2'),
        ({'hop_length': 0}, 'hop_length must be in'),
        ({'window': 'kaiser'}, 'unknown window'),
    ],
)
def test_tracker_rejects_bad_configuration(kwargs, message):
    args = {'frame_length': 64, 'hop_length': 32, 'window': 'hann'} | kwargs
    with pytest.raises(SignalError, match=message):
        BandRmsTracker(FS, 1, args['frame_length'], args['hop_length'], [], window=args['window'])


@pytest.mark.parametrize('n', [4096, 4095])
def test_amplitude_from_power_reads_a_tone_like_the_amplitude_spectrum(n):
    """The replay report's spectra (from averaged power) and the live view's (from samples)
    give one amplitude: a tone of amplitude A on a bin reads A in both."""
    from gerotor_ros.core.signal.bands import amplitude_from_power, power_spectrum
    from gerotor_ros.core.signal.spectra import amplitude_spectrum

    fs = 51200.0
    t = np.arange(n) / fs
    k = 300
    x = 2.5 * np.cos(2 * np.pi * k * fs / n * t + 0.4) + 0.7 * np.sin(2 * np.pi * 37 * fs / n * t)
    x -= x.mean()
    freqs, power = power_spectrum(x, fs, 'hann')
    amplitude = amplitude_from_power(power, n, 'hann')
    assert amplitude[k] == pytest.approx(2.5, rel=1e-9)
    assert amplitude[37] == pytest.approx(0.7, rel=1e-9)
    assert amplitude == pytest.approx(amplitude_spectrum(x, fs)[1], rel=1e-9, abs=1e-12)
