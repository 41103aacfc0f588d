"""Order tracking, TSA, spectra, envelope and indicators against analytic answers and scipy."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import signal as sps
from scipy import stats

from gerotor_ros.core.errors import SignalError
from gerotor_ros.core.monitoring.chain import AngleSource, ChannelMonitor
from gerotor_ros.core.monitoring.config import MonitorConfig
from gerotor_ros.core.signal import indicators as ind
from gerotor_ros.core.signal.order import (
    AngleClock,
    OrderResampler,
    ShaftSpec,
    TachDetector,
    detect_pulses,
    train_shafts,
)
from gerotor_ros.core.signal.spectra import (
    amplitude_spectrum,
    band_envelope_spectrum,
    envelope_spectrum,
    harmonic_amplitudes,
    mesh_harmonic_rms,
    sideband_amplitudes,
)
from gerotor_ros.core.signal.tsa import (
    SynchronousAverager,
    comb_response,
    gear_signals,
    order_spectrum,
    synchronous_average,
)

FS = 51200.0


def _in_blocks(rng, n, low=1, high=3000):
    i = 0
    while i < n:
        k = int(rng.integers(low, high))
        yield slice(i, min(i + k, n))
        i += k


def _pulse_train(edges_s, n, width_s=1e-3, high=5.0):
    """Pulses with linear ramps so the mid-level crossing is known analytically."""
    t = np.arange(n) / FS
    v = np.zeros(n)
    for e in edges_s:
        rise = np.clip((t - e) * FS / 4 + 0.5, 0, 1)  # 4-sample ramp through 0.5 * high at e
        fall = np.clip((t - e - width_s) * FS / 4 + 0.5, 0, 1)
        v += high * (rise - fall)
    return v


def test_tach_edges_are_interpolated_to_sub_sample_accuracy():
    edges = 0.01 + np.cumsum(np.full(40, 1 / 11.7) + 1e-4 * np.sin(np.arange(40)))
    x = _pulse_train(edges, int(4 * FS))
    found = detect_pulses(x, FS, 1.5, 3.5)
    assert found.size == edges.size
    assert np.max(np.abs(found - edges)) < 1e-3 / FS


def test_tach_in_random_blocks_equals_batch_and_glitches_are_debounced():
    rng = np.random.default_rng(3)
    edges = 0.005 + np.arange(30) / 20.0
    x = _pulse_train(edges, int(1.6 * FS))
    x[int(0.3 * FS) + 5] = 5.0  # a one-sample spike 0.3 ms after an edge... debounced
    x[int(0.3 * FS) + 4] = 0.0
    batch = detect_pulses(x, FS, min_period_s=5e-3)
    det = TachDetector(FS, min_period_s=5e-3)
    online = np.concatenate([det.update(x[s]) for s in _in_blocks(rng, x.size)])
    assert np.array_equal(batch, online)
    assert batch.size == edges.size


def test_tach_rejects_nan():
    with pytest.raises(SignalError, match='NaN'):
        TachDetector(FS).update(np.array([0.0, np.nan]))


def test_angle_clock_inverts_a_known_speed_law():
    # theta(t) = w t + a sin(W t): monotone since a W < w.
    w, a, big_w = 2 * np.pi * 12.0, 0.05, 2 * np.pi * 3.0
    t_knots = np.linspace(0, 2, 400)
    clock = AngleClock()
    clock.add(t_knots, w * t_knots + a * np.sin(big_w * t_knots))
    t_true = np.linspace(0.1, 1.9, 1000)
    theta = w * t_true + a * np.sin(big_w * t_true)
    assert np.max(np.abs(clock.time_at(theta) - t_true)) < 1e-7
    speed = clock.speed_at(theta[100:200])
    assert speed == pytest.approx(w + a * big_w * np.cos(big_w * t_true[100:200]), rel=1e-4)


@pytest.mark.parametrize(
    ('times', 'angles', 'message'),
    [
        ([0.0, 0.1, 0.1], [0.0, 1.0, 2.0], 'increasing times'),
        ([0.0, 0.1, 0.2], [0.0, 1.0, 1.0], 'zero speed'),
        ([0.0, np.nan], [0.0, 1.0], 'NaN'),
    ],
)
def test_angle_clock_rejects_bad_readings(times, angles, message):
    with pytest.raises(SignalError, match=message):
        AngleClock().add(times, angles)


def test_angle_clock_refuses_queries_outside_the_tracked_range():
    clock = AngleClock()
    clock.add(np.arange(6) * 0.1, np.arange(6) * 1.0)
    with pytest.raises(SignalError, match='outside the tracked range'):
        clock.time_at(np.array([4.5]))


def _ramp_signal(seconds, rpm0, rpm1, order, amplitude=1.0):
    """Input-shaft angle of a linear speed ramp and a tone locked to ``order`` of it."""
    t = np.arange(int(seconds * FS)) / FS
    w0, w1 = rpm0 / 60 * 2 * np.pi, rpm1 / 60 * 2 * np.pi
    theta = w0 * t + 0.5 * (w1 - w0) / seconds * t**2
    return t, theta, amplitude * np.cos(order * theta)


def _resample(x, t, theta, shaft, m, rng=None):
    clock = AngleClock()
    knots = np.arange(0, theta[-1], 2 * np.pi / 64)  # 64-line encoder readings
    clock.add(np.interp(knots, theta, t), knots)
    res = OrderResampler(FS, shaft, m, min_speed_rpm=600.0)
    if rng is None:
        res.add_samples(x)
        return res.revolutions(clock)
    rows, numbers = [], []
    for s in _in_blocks(rng, x.size):
        res.add_samples(x[s])
        n, r = res.revolutions(clock)
        numbers.append(n)
        rows.append(r)
    return np.concatenate(numbers), np.vstack(rows)


def test_resampling_a_ramp_locks_the_tone_to_its_order():
    t, theta, x = _ramp_signal(3.0, 700.0, 1400.0, order=36)
    numbers, revs = _resample(x, t, theta, ShaftSpec('input', 1.0), 1024)
    assert revs.shape[0] >= 40
    expected = np.cos(36 * 2 * np.pi * np.arange(1024) / 1024)
    assert np.max(np.abs(revs - expected)) < 2e-3
    assert np.all(np.diff(numbers) == 1)


def test_resampling_other_shafts_uses_the_gear_ratio():
    # A tone at the idler's mesh order (31 per idler rev) = 36 per input rev.
    t, theta, x = _ramp_signal(2.0, 800.0, 800.0, order=36)
    idle = train_shafts()[1]
    assert idle.ratio == pytest.approx(36 / 31)
    _, revs = _resample(x, t, theta, idle, 1024)
    spec = order_spectrum(synchronous_average(revs))
    assert spec[31] == pytest.approx(1.0, abs=3e-3)


def test_resampling_in_random_blocks_equals_one_call():
    t, theta, x = _ramp_signal(2.0, 900.0, 1300.0, order=24)
    x = x + 0.3 * np.random.default_rng(0).standard_normal(x.size)
    shaft = ShaftSpec('output', 1.5)
    n1, r1 = _resample(x, t, theta, shaft, 512)
    n2, r2 = _resample(x, t, theta, shaft, 512, rng=np.random.default_rng(1))
    assert np.array_equal(n1, n2)
    assert np.allclose(r1, r2, atol=1e-12)


def test_tsa_returns_a_periodic_signal_exactly():
    m = 256
    j = np.arange(m)
    periodic = np.sin(2 * np.pi * 36 * j / m) + 0.3 * np.cos(2 * np.pi * 3 * j / m + 0.2)
    assert np.allclose(synchronous_average(np.tile(periodic, (32, 1))), periodic, atol=1e-14)


def test_tsa_noise_falls_as_one_over_root_n():
    rng = np.random.default_rng(7)
    m = 512
    for n in (4, 16, 64):
        residual = [np.std(synchronous_average(rng.standard_normal((n, m)))) for _ in range(30)]
        assert np.mean(residual) == pytest.approx(1 / math.sqrt(n), rel=0.10)


@pytest.mark.parametrize('order', [5.1667, 0.861, 7.25])
def test_tsa_rejects_a_non_integer_order_as_the_comb_formula_predicts(order):
    m, n = 1024, 64
    theta = 2 * np.pi * np.arange(n * m) / m
    revs = np.cos(order * theta).reshape(n, m)
    amplitude = np.max(np.abs(synchronous_average(revs)))
    assert amplitude == pytest.approx(float(comb_response(order, n)), rel=0.03, abs=2e-3)
    assert comb_response(order, n) <= 1 / (n * abs(math.sin(math.pi * order))) + 1e-12


def test_online_averager_modes():
    rng = np.random.default_rng(2)
    revs = rng.standard_normal((40, 64))
    block = SynchronousAverager(64, 'block', 16)
    records = block.add(revs[:20]) + block.add(revs[20:])
    assert [n for _, n in records] == [16, 16]
    assert np.allclose(records[1][0], revs[16:32].mean(axis=0))
    running = SynchronousAverager(64, 'running', 16).add(revs)
    assert np.allclose(running[-1][0], revs.mean(axis=0)) and running[-1][1] == 40
    expo = SynchronousAverager(64, 'exponential', 8)
    y = revs[:8].mean(axis=0)
    for rev in revs[8:]:
        y = y + (rev - y) / 8
    assert np.allclose(expo.add(revs)[-1][0], y)


def test_gear_signals_separate_regular_residual_and_difference():
    m, z = 1024, 36
    j = 2 * np.pi * np.arange(m) / m
    mesh = 2.0 * np.cos(z * j) + 0.5 * np.cos(2 * z * j)
    shaft = 0.4 * np.cos(j)
    sideband = 0.2 * np.cos((z + 1) * j)
    fault = 0.1 * np.cos(7 * j)
    sig = gear_signals(mesh + shaft + sideband + fault, z, harmonics=3)
    assert np.allclose(sig.residual, sideband + fault, atol=1e-12)
    assert np.allclose(sig.difference, fault, atol=1e-12)
    assert np.allclose(sig.regular, mesh + shaft + sideband, atol=1e-12)
    assert sig.mesh_amplitudes == pytest.approx([2.0, 0.5, 0.0], abs=1e-12)


def test_indicators_against_known_values():
    rng = np.random.default_rng(5)
    gauss = rng.standard_normal(200_000)
    assert ind.kurtosis(gauss) == pytest.approx(3.0, abs=0.05)
    assert ind.kurtosis(gauss) == pytest.approx(stats.kurtosis(gauss, fisher=False), rel=1e-12)
    sine = np.sin(2 * np.pi * np.arange(4096) / 64)
    assert ind.kurtosis(sine) == pytest.approx(1.5, rel=1e-9)
    assert ind.crest_factor(sine) == pytest.approx(math.sqrt(2), rel=1e-6)
    assert ind.fm0(sine, np.array([1.0])) == pytest.approx(2.0, rel=1e-6)
    na4 = ind.Na4()
    values = [na4.update(rng.standard_normal(4096)) for _ in range(10)]
    assert np.mean(values) == pytest.approx(3.0, abs=0.15)
    assert ind.harmonic_ratios(np.array([2.0, 1.0, 3.0])) == (0.5, 1.5)
    with pytest.raises(SignalError, match='constant'):
        ind.kurtosis(np.ones(10))
    pair = ind.kurtosis_and_crest_factor(gauss)
    d = gauss - gauss.mean()
    assert pair == pytest.approx((stats.kurtosis(gauss, fisher=False),
                                  np.max(np.abs(d)) / np.std(gauss)), rel=1e-12)  # fmt: skip


def test_mesh_harmonic_rms_counts_each_bin_of_overlapping_windows_once():
    freqs = np.arange(0, 2001, 5.0)
    power = np.random.default_rng(4).random(freqs.size)
    # Windows of +-130 Hz around multiples of 200 Hz overlap; a bin inside two counts once.
    inside = np.zeros(freqs.size, bool)
    for k in range(1, 11):
        inside |= np.abs(freqs - 200.0 * k) <= 130.0
    expected = math.sqrt(power[inside].sum())
    assert mesh_harmonic_rms(freqs, power, 200.0, 130.0, 2000.0) == pytest.approx(expected)


def test_tach_edge_time_is_the_mid_level_crossing_even_if_it_fell_in_the_previous_block():
    # A slow ramp crosses the mid level (2.5 V) in one block and reaches 3.5 V in the next.
    x = np.concatenate([np.zeros(100), np.linspace(0, 5, 101), np.full(100, 5.0)])
    crossing = (100 + 50) / FS  # 2.5 V is reached at ramp sample 50
    for split in (149, 151, 170, 200):  # 2.5 V before the split, 3.5 V (sample 170) after
        det = TachDetector(FS)
        edges = np.concatenate([det.update(x[:split]), det.update(x[split:])])
        assert edges == pytest.approx([crossing], abs=1e-9 / FS)


def test_harmonic_and_sideband_amplitudes_of_a_synthetic_mesh_signal():
    t = np.arange(int(FS)) / FS
    f_m, f_p = 420.0, 70.0
    x = (
        3 * np.cos(2 * np.pi * f_m * t)
        + 1.2 * np.cos(2 * np.pi * 2 * f_m * t + 1)
        + 0.4 * np.cos(2 * np.pi * (f_m - f_p) * t)
    )
    assert harmonic_amplitudes(x, FS, f_m, 3) == pytest.approx([3.0, 1.2, 0.0], abs=1e-9)
    lower, upper = sideband_amplitudes(x, FS, f_m, f_p, 2)
    assert lower == pytest.approx([0.4, 0.0], abs=1e-9)
    assert upper == pytest.approx([0.0, 0.0], abs=1e-9)


def test_envelope_spectrum_finds_the_modulation_line_both_ways():
    t = np.arange(2**15) / FS
    f_mod = 50 * FS / 2**15  # on a bin of the envelope spectrum
    x = 2.0 * (1 + 0.5 * np.cos(2 * np.pi * f_mod * t)) * np.cos(2 * np.pi * 5000 * t)
    f1, e1 = envelope_spectrum(x, FS, (3000.0, 8000.0))
    f2, e2 = band_envelope_spectrum(x, FS, (3000.0, 8000.0))
    for f, e in ((f1, e1), (f2, e2)):
        k = np.argmin(np.abs(f - f_mod))
        assert e[k] == pytest.approx(1.0, rel=0.02)  # envelope line = depth * carrier amplitude
        assert np.argmax(e[f > 5]) == np.argmin(np.abs(f[f > 5] - f_mod))
    # The scipy route agrees with a direct Hilbert envelope.
    assert np.allclose(
        np.abs(sps.hilbert(x))[1000:-1000],
        2.0 * (1 + 0.5 * np.cos(2 * np.pi * f_mod * t))[1000:-1000],
        rtol=1e-3,
    )


def test_amplitude_spectrum_reads_the_amplitude_of_a_bin_centred_sine():
    n = 4096
    x = 0.7 * np.sin(2 * np.pi * 100 * FS / n * np.arange(n) / FS)
    f, a = amplitude_spectrum(x, FS)
    assert a[100] == pytest.approx(0.7, rel=1e-9)


def _monitor_run(x, tach, rng=None):
    config = MonitorConfig(tsa_revs=8, frame_s=0.16)
    angle = AngleSource(FS)
    mon = ChannelMonitor(FS, config, angle)
    records, frames = [], []
    slices = _in_blocks(rng, x.size, 200, 5000) if rng is not None else [slice(0, x.size)]
    for s in slices:
        angle.add_tach(tach[s])
        mon.add_samples(x[s])
        records += mon.tsa_records()
        frames += mon.frames()
    return records, frames


def test_the_monitoring_chain_in_random_blocks_equals_one_call_and_reads_the_speed():
    t, theta, tone = _ramp_signal(4.0, 1000.0, 1000.0, order=36, amplitude=2.0)
    rng = np.random.default_rng(11)
    x = tone + 0.1 * rng.standard_normal(t.size)
    tach = np.where(np.mod(theta / (2 * np.pi), 1.0) < 0.05, 5.0, 0.0)
    rec1, fr1 = _monitor_run(x, tach)
    rec2, fr2 = _monitor_run(x, tach, np.random.default_rng(4))
    # Records of different shafts complete in an order that depends on the blocks; per shaft
    # they are the same.
    rec1.sort(key=lambda r: (r.shaft, r.end_time_s))
    rec2.sort(key=lambda r: (r.shaft, r.end_time_s))
    assert [(r.shaft, r.n_averages) for r in rec1] == [(r.shaft, r.n_averages) for r in rec2]
    assert {r.shaft for r in rec1} == {'input', 'idle', 'output'}
    for a, b in zip(rec1, rec2):
        assert a.end_time_s == pytest.approx(b.end_time_s, abs=1e-12)
        assert np.allclose(a.tsa, b.tsa, atol=1e-10)
    assert len(fr1) == len(fr2) >= 20
    for a, b in zip(fr1, fr2):
        assert a.values.keys() == b.values.keys()
        assert all(a.values[k] == pytest.approx(b.values[k], rel=1e-9) for k in a.values)
    inputs = [r for r in rec1 if r.shaft == 'input']
    assert inputs and inputs[0].speed_rpm == pytest.approx(1000.0, rel=1e-3)
    assert inputs[0].values['mesh_h1'] == pytest.approx(2.0, rel=0.01)
    assert fr1[3].speed_rpm == pytest.approx(1000.0, rel=1e-3)
    assert fr1[3].values['mesh_h1'] == pytest.approx(2.0, rel=0.01)


def test_the_chain_without_tach_pulses_reports_frames_without_speed():
    x = np.random.default_rng(0).standard_normal(int(5 * FS))
    _, frames = _monitor_run(x, np.zeros(x.size))
    assert frames and all(math.isnan(f.speed_rpm) for f in frames)
    assert all('rms0' not in f.values for f in frames)
    with pytest.raises(SignalError, match='NaN'):
        ChannelMonitor(FS, MonitorConfig(), AngleSource(FS)).add_samples(np.array([1.0, np.nan]))
