"""Sensor emulation: filters, decimation, tach/encoder consistency, streaming, determinism."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import signal as sps

from gerotor_ros.core.errors import ParameterError
from gerotor_ros.core.model.params import ModelParams
from gerotor_ros.core.model.profile import SpeedProfile
from gerotor_ros.core.rig.sensors import FirDecimator, SensorParams, _housing_sos, _mode_sos
from gerotor_ros.core.rig.simulated import SimulatedRig
from gerotor_ros.core.signal.bands import Band, band_levels

FS = 51200.0
CHANNELS = ['accel_x', 'accel_y', 'mic', 'tach']


def _rig(rpm=700.0, seed=1, block=1024, **sensor):
    return SimulatedRig(
        ModelParams.from_mapping(),
        SensorParams(**sensor),
        SpeedProfile(rpm),
        CHANNELS,
        block,
        seed,
    )


def _run(rig, blocks):
    out = [rig.next_block() for _ in range(blocks)]
    return np.vstack([b.samples for b in out]), {
        k: np.concatenate([b.truth[k] for b in out]) for k in out[0].truth
    }


def test_housing_mode_filter_peaks_at_its_frequency_with_the_analogue_gain():
    fs = 204800.0
    sos = _mode_sos(4800.0, 0.03, fs)
    w, h = sps.sosfreqz(sos, worN=2**16, fs=fs)
    assert w[np.argmax(np.abs(h))] == pytest.approx(4800.0, rel=2e-3)
    assert np.max(np.abs(h)) == pytest.approx(1 / (2 * 0.03), rel=0.02)  # Q = 1/(2 zeta)
    # Mass line plus modes: the high-frequency limit of s^2/(s^2+...) is 1 per mode.
    params = SensorParams()
    _, h_total = sps.sosfreqz(_housing_sos(params, params.mode_gains_x, fs), worN=[100.0], fs=fs)
    assert abs(h_total[0]) == pytest.approx(1 / params.housing_mass_kg, rel=0.01)


def test_fir_decimator_rejects_the_alias_band_by_100_db_and_keeps_the_passband():
    dec = FirDecimator(4, 204800.0, 1)
    assert dec.stopband_db <= -100.0
    w, h = sps.freqz(dec.h, worN=4096, fs=204800.0)
    assert np.max(np.abs(np.abs(h[w <= 0.4 * FS]) - 1)) < 1e-3


def test_fir_decimator_in_random_blocks_equals_one_call():
    rng = np.random.default_rng(0)
    x = rng.standard_normal((8000, 2))
    whole = FirDecimator(4, 204800.0, 2)(x)
    dec = FirDecimator(4, 204800.0, 2)
    parts, i = [], 0
    while i < x.shape[0]:
        n = int(rng.integers(1, 700))
        parts.append(dec(x[i : i + n]))
        i += n
    assert np.allclose(np.vstack(parts), whole, atol=1e-12)
    assert whole.shape[0] == 2000


def test_accelerometer_spectrum_shows_the_mesh_frequency_and_its_harmonics():
    x, _ = _run(_rig(700.0), 60)
    acc = x[10240:, 0]
    freqs = np.fft.rfftfreq(acc.size, 1 / FS)
    amp = np.abs(np.fft.rfft(acc * np.hanning(acc.size)))
    floor = np.median(amp)
    for harmonic in (1, 2, 3):
        near = np.abs(freqs - 420.0 * harmonic) < 3.0
        assert np.max(amp[near]) > 30 * floor, harmonic


def test_tach_pulses_give_the_simulated_speed_and_match_the_encoder():
    x, truth = _run(_rig(1200.0), 40)
    tach = x[:, 3]
    rising = np.flatnonzero((tach[1:] > 2.5) & (tach[:-1] <= 2.5)) + 1
    period = np.diff(rising) / FS
    assert 60 / np.mean(period) == pytest.approx(1200.0, rel=2e-3)
    # Each pulse starts where the encoder angle passes a whole revolution.
    theta = truth['theta1_rad']
    rev = np.floor(theta / (2 * np.pi))
    crossings = np.flatnonzero(np.diff(rev) > 0) + 1
    assert np.array_equal(
        rising, crossings[-rising.size :] if crossings.size > rising.size else crossings
    )
    counts = truth['encoder_rad'] * 4 * 1024 / (2 * np.pi)
    assert np.allclose(counts, np.round(counts))
    assert np.max(np.abs(truth['encoder_rad'] - theta)) <= 2 * np.pi / 4096


def test_microphone_is_calibrated_to_about_73_dba_at_700_rpm():
    x, _ = _run(_rig(700.0), 40)
    levels = band_levels(x[5120:, 2:3], FS, [], a_weighted=True)
    assert levels.values['dba'][0] == pytest.approx(73.0, abs=1.5)


def test_cavitation_bursts_raise_the_high_band_above_onset_only():
    def rms2(rpm, enabled):
        x, _ = _run(_rig(rpm, cavitation_enabled=enabled, cavitation_scale_rpm=150.0), 30)
        return band_levels(x[10240:, :1], FS, [Band('hi', 3000, 25600)]).values['hi'][0]

    assert rms2(3000.0, True) > 1.05 * rms2(3000.0, False)
    assert rms2(700.0, True) == pytest.approx(rms2(700.0, False), rel=0.02)


def test_blocks_of_any_size_give_the_same_samples_and_the_seed_fixes_them():
    a, truth_a = _run(_rig(block=1024, cavitation_enabled=True), 8)
    b, truth_b = _run(_rig(block=256, cavitation_enabled=True), 32)
    assert np.allclose(a, b, atol=1e-9)
    assert np.array_equal(truth_a['theta1_rad'], truth_b['theta1_rad'])
    c, _ = _run(_rig(block=1024, cavitation_enabled=True), 8)
    assert np.array_equal(a, c)
    d, _ = _run(_rig(block=1024, seed=2, cavitation_enabled=True), 8)
    assert not np.allclose(a[:, 0], d[:, 0])


def test_bad_sensor_settings_are_rejected():
    with pytest.raises(ParameterError, match='DAQ sample rate 48000 Hz is not one of'):
        SensorParams(sample_rate_hz=48000.0)
    with pytest.raises(ParameterError, match='unknown or no DAQ channels'):
        SimulatedRig(
            ModelParams.from_mapping(), SensorParams(), SpeedProfile(700.0), ['volts'], 1024, 0
        )
