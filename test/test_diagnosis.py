"""Diagnosis against the model: the fluctuation factor of a recording and its margin to rattle.

Order coefficients against signals with known content; the fit on sim_rig recordings with a
known lambda and a tooth-error scale, housing mass and microphone gain it is not told
(bench/bench_diagnosis.py runs the issue's whole matrix); ``gerotor replay --diagnose`` on a
bag, and on bags it cannot diagnose.
"""

from __future__ import annotations

import json
import subprocess

import numpy as np
import pytest
from bagtools import synthetic_stream, write_bag, write_rig_bag
from conftest import BIN

from gerotor_ros.core.diagnosis.features import FeatureRecorder, Orders
from gerotor_ros.core.diagnosis.grid import MODEL_UNKNOWNS, grid_setup
from gerotor_ros.core.diagnosis.verdict import diagnose
from gerotor_ros.core.errors import DiagnosisError
from gerotor_ros.core.model.critical import critical_fluctuation_factors
from gerotor_ros.core.model.params import ModelParams
from gerotor_ros.core.rig.config import SIM_RIG_SPECS
from gerotor_ros.core.rig.simulated import build_rig
from gerotor_ros.core.stream import ChannelInfo, StreamInfo
from gerotor_ros.study.rig_runs import diagnosis_recording

pytestmark = pytest.mark.xdist_group('diagnosis')  # one worker: the model grids are shared


@pytest.fixture(scope='module', autouse=True)
def grid_cache(tmp_path_factory):
    """One model-grid cache for this module and the ``gerotor`` processes it starts."""
    path = tmp_path_factory.mktemp('grid_cache')
    mp = pytest.MonkeyPatch()
    mp.setenv('GEROTOR_CACHE_DIR', str(path))
    yield path
    mp.undo()


def tolerance(truth: float) -> float:
    """The issue's accuracy: max(0.3, 15 % of the truth)."""
    return max(0.3, 0.15 * truth)


def rig_values(rpm, lam, ste, mass=4.0, mic=0.0082, seed=1, **extra):
    return SIM_RIG_SPECS.validate({
        'input_speed_rpm': rpm, 'seed': seed, 'housing_mass_kg': mass,
        'mic_gain_pa_per_m_s2': mic, 'model.fluctuation_factor': lam, 'model.ste_scale': ste,
        **extra,
    })  # fmt: skip


def test_order_coefficients_and_encoder_count_match_the_signals_that_made_them():
    fs, rpm, lines = 51200.0, 900.0, 1024
    orders = Orders(chamber=6.0, mesh=36.0)
    n = int(6 * fs)
    t = np.arange(n) / fs
    omega = rpm / 60 * 2 * np.pi
    ripple = 8e-4 * np.cos(6 * omega * t + 0.3) + 2e-4 * np.sin(12 * omega * t)
    theta = omega * t + ripple
    count = 2 * np.pi / (4 * lines)
    vib = 3.0 * np.cos(6 * theta) + 0.7 * np.cos(36 * theta + 1.0) + 0.05 * np.cos(72 * theta)
    info = StreamInfo(fs, 1024, (ChannelInfo('accel_x', 'm/s^2'),), 'file', {})
    rec = FeatureRecorder()
    rec.add_info(info)
    for k in range(0, n, 1024):
        rec.add_block(round(k * 1e9 / fs), ['accel_x'], vib[k : k + 1024, None])
    for k in range(0, n, 102):  # ~500 readings/s of a quantised x4 encoder
        rec.add_encoder(round(k * 1e9 / fs), float(np.floor(theta[k] / count) * count))
    assert rec.encoder_resolution_rad() == pytest.approx(count, rel=1e-9)
    (b,) = rec.bins(orders)
    assert b.speed_rpm == pytest.approx(rpm, rel=1e-5)
    assert abs(b.encoder['chamber_1'][0]) == pytest.approx(8e-4, rel=0.02)
    assert abs(b.encoder['chamber_2'][0]) == pytest.approx(2e-4, rel=0.05)
    # The angle between readings is interpolated: its error (ripple, counts) costs a little.
    assert abs(b.vibration['chamber'][0]) == pytest.approx(3.0, rel=5e-3)
    assert abs(b.vibration['mesh'][0]) == pytest.approx(0.7, rel=0.02)
    assert abs(b.vibration['mesh2'][0]) == pytest.approx(0.05, rel=0.02)
    assert abs(b.vibration['upper'][0]) < 1e-3  # no sideband in this signal


def test_a_wrapped_joint_position_gives_the_coefficients_of_a_cumulative_counter():
    fs, rpm = 51200.0, 1200.0
    n = int(4 * fs)
    t = np.arange(n) / fs
    omega = rpm / 60 * 2 * np.pi
    theta = omega * t + 5e-4 * np.cos(6 * omega * t)
    vib = np.cos(36 * theta)[:, None]
    info = StreamInfo(fs, 1024, (ChannelInfo('accel_x', 'm/s^2'),), 'file', {})
    results = []
    for wrap in (False, True):
        rec = FeatureRecorder()
        rec.add_info(info)
        for k in range(0, n, 1024):
            rec.add_block(round(k * 1e9 / fs), ['accel_x'], vib[k : k + 1024])
        for k in range(0, n, 102):
            value = np.angle(np.exp(1j * theta[k])) if wrap else theta[k]  # [-pi, pi]
            rec.add_encoder(round(k * 1e9 / fs), float(value))
        (b,) = rec.bins(Orders(6.0, 36.0))
        results.append((abs(b.encoder['chamber_1'][0]), abs(b.vibration['mesh'][0])))
    assert results[1] == pytest.approx(results[0], rel=1e-9)
    assert results[0][0] == pytest.approx(5e-4, rel=0.02)


@pytest.mark.parametrize(('reading_hz', 'seen'), [(500.0, True), (200.0, False), (400.0, False)])
def test_a_chamber_ripple_the_encoder_readings_alias_to_0_hz_or_nyquist_is_left_out(
    reading_hz, seen
):
    fs, rpm = 51200.0, 2000.0  # chamber order 6: 200 Hz
    n = int(4 * fs)
    t = np.arange(n) / fs
    omega = rpm / 60 * 2 * np.pi
    theta = omega * t + 5e-4 * np.cos(6 * omega * t)
    info = StreamInfo(fs, 1024, (ChannelInfo('accel_x', 'm/s^2'),), 'file', {})
    rec = FeatureRecorder()
    rec.add_info(info)
    vib = np.cos(36 * theta)[:, None]
    for k in range(0, n, 1024):
        rec.add_block(round(k * 1e9 / fs), ['accel_x'], vib[k : k + 1024])
    for k in range(0, n, round(fs / reading_hz)):
        rec.add_encoder(round(k * 1e9 / fs), float(theta[k]))
    (b,) = rec.bins(Orders(6.0, 36.0))
    assert ('chamber_1' in b.encoder) is seen
    if seen:
        assert abs(b.encoder['chamber_1'][0]) == pytest.approx(5e-4, rel=0.02)


def test_the_grid_never_sees_what_the_recording_should_tell():
    values = rig_values(700.0, 2.5, 0.7)
    rec = diagnosis_recording(values, 1.0)
    model = ModelParams.from_mapping(rec.info.extra['model'])
    setup = grid_setup(rec, model, 700.0)
    for name, reset in MODEL_UNKNOWNS.items():
        assert setup.params[name] == reset
    assert setup.encoder_lines == values['encoder_lines']
    assert setup.encoder_step == round(51200 / values['encoder_rate_hz'])


CASES = [
    # rpm, true lambda, and what the fit is not told: ste_scale, housing mass (kg), mic gain
    (700.0, 0.5, 0.7, 3.0, 0.02),
    (700.0, 2.5, 1.5, 6.0, 0.004),
    (2000.0, 1.5, 2.4, 2.5, 0.0082),
    (2000.0, 4.0, 0.7, 4.0, 0.02),
]


@pytest.mark.parametrize(('rpm', 'lam', 'ste', 'mass', 'mic'), CASES)
def test_the_fluctuation_factor_is_found_with_an_interval_that_covers_it(rpm, lam, ste, mass, mic):
    rec = diagnosis_recording(rig_values(rpm, lam, ste, mass, mic, seed=5), 6.0)
    d = diagnose(rec, ModelParams.from_mapping(), jobs=2)
    ff = d['fluctuation_factor']
    assert abs(ff['estimate'] - lam) <= tolerance(lam), ff
    assert ff['low'] <= lam <= ff['high'], ff
    assert ff['high'] - ff['low'] < 2.0  # an interval that says something
    assert d['speed_rpm'] == pytest.approx(rpm, rel=1e-3)
    critical = d['critical_fluctuation_factor']
    loss = critical['contact_loss']
    assert d['margin']['estimate'] == pytest.approx(loss - ff['estimate'])
    # More tooth error, earlier contact loss: the low end takes the worst tooth error allowed.
    assert critical['contact_loss_at_ste_high'] <= loss
    assert d['margin']['low'] == pytest.approx(critical['contact_loss_at_ste_high'] - ff['high'])
    low, high = d['ste_scale_interval']
    assert low <= d['ste_scale'] <= high
    expected = 'none' if ff['estimate'] < loss else None
    if expected:
        assert d['impact_regime_predicted'] == expected


def test_a_healthy_recording_gets_a_positive_margin_and_no_impacts_predicted():
    ste, lam = 0.7, 0.3
    truth = critical_fluctuation_factors(ModelParams.from_mapping(ste_scale=ste), 700.0)
    assert truth.contact_loss > lam + 0.3  # healthy by the model's own truth
    rec = diagnosis_recording(rig_values(700.0, lam, ste, 5.0, 0.01, seed=7), 6.0)
    d = diagnose(rec, ModelParams.from_mapping(), jobs=2)
    assert d['margin']['estimate'] > 0
    assert d['margin']['low'] > 0
    assert d['impact_regime_predicted'] == 'none'
    assert d['critical_fluctuation_factor']['contact_loss'] == pytest.approx(
        truth.contact_loss, abs=0.35
    )


def test_a_dead_vibration_channel_leaves_the_encoder_to_find_lambda():
    rig = build_rig(rig_values(700.0, 1.5, 1.0, seed=4))
    info = rig.stream_info()
    rec = FeatureRecorder()
    rec.add_info(info)
    column = info.channel_names.index('accel_x')
    for k in range(int(6.5 * 50)):  # 1024-sample blocks at 51.2 kHz
        index = rig.next_index
        block = rig.next_block()
        if k < 25:
            continue
        stamp = round(index * 1e9 / 51200)
        data = block.samples.copy()
        data[:, column] = 0.0  # the sensor died: a constant output
        rec.add_block(stamp, info.channel_names, data)
        for j in range(-index % 102, 1024, 102):
            rec.add_encoder(stamp + round(j * 1e9 / 51200), float(block.truth['encoder_rad'][j]))
    d = diagnose(rec, ModelParams.from_mapping(), jobs=2)
    assert set(d['fit']['features']) == {'encoder_chamber_1', 'encoder_chamber_2'}
    assert any('no vibration ratio used' in n for n in d['notes'])
    ff = d['fluctuation_factor']
    assert abs(ff['estimate'] - 1.5) <= tolerance(1.5)
    assert ff['low'] <= 1.5 <= ff['high']


def test_without_a_shaft_angle_the_diagnosis_says_so():
    rec = FeatureRecorder()
    info = StreamInfo(51200.0, 1024, (ChannelInfo('accel_x', 'm/s^2'),), 'file', {})
    rec.add_info(info)
    rec.add_block(0, ['accel_x'], np.zeros((1024, 1)))
    with pytest.raises(DiagnosisError, match='no shaft angle'):
        rec.bins(Orders(6.0, 36.0))


def gerotor(*args):
    return subprocess.run([str(BIN / 'gerotor'), *args], capture_output=True, text=True)


def test_replay_diagnose_writes_the_diagnosis_into_the_report(tmp_path):
    values = rig_values(700.0, 2.5, 1.5, 6.0, 0.004, seed=9)
    bag = write_rig_bag(build_rig(values), 6.0, tmp_path / 'bag', 0.5, 500.0)
    out = tmp_path / 'report'
    run = gerotor('replay', str(bag), '--out', str(out), '--diagnose', '--model-seconds', '0')
    assert run.returncode == 0, run.stderr
    assert 'diagnosis at 700 rpm: lambda' in run.stdout
    d = json.loads((out / 'report.json').read_text())['diagnosis']
    assert set(d) >= {
        'fluctuation_factor', 'critical_fluctuation_factor', 'margin',
        'impact_regime_predicted', 'speed_rpm', 'fit', 'bins',
    }  # fmt: skip
    ff = d['fluctuation_factor']
    assert abs(ff['estimate'] - 2.5) <= tolerance(2.5)
    assert ff['low'] <= 2.5 <= ff['high']
    assert d['angle_source'] == 'encoder'
    assert set(d['fit']['features']) >= {'encoder_chamber_1', 'vibration_chamber_over_mesh'}
    assert d['margin']['estimate'] < 0 and d['impact_regime_predicted'] != 'none'
    page = (out / 'report.html').read_text()
    assert 'Diagnosis: margin to rattle' in page
    assert (out / 'diagnosis.png').stat().st_size > 10_000


def test_replay_diagnose_of_a_bag_without_a_shaft_angle_reports_why(tmp_path):
    names, samples = synthetic_stream(4.0, 700.0)
    bag = tmp_path / 'bag'
    write_bag(bag, names[:1], samples[:, :1])
    out = tmp_path / 'report'
    run = gerotor('replay', str(bag), '--out', str(out), '--diagnose', '--speed-rpm', '700')
    assert run.returncode == 0, run.stderr
    report = json.loads((out / 'report.json').read_text())
    assert 'no shaft angle' in report['diagnosis']['error']
    assert any(p.startswith('diagnosis:') for p in report['problems'])
    assert 'Not possible' in (out / 'report.html').read_text()


def test_on_a_run_up_the_model_follows_the_measured_speed_profile(tmp_path):
    values = SIM_RIG_SPECS.validate({
        'input_speed_rpm': 700.0, 'ramp_end_rpm': 1400.0, 'ramp_start_s': 1.0,
        'ramp_duration_s': 3.0, 'channels': ['accel_x', 'tach'],
    })  # fmt: skip
    bag = write_rig_bag(build_rig(values), 5.0, tmp_path / 'bag')
    out = tmp_path / 'report'
    run = gerotor('replay', str(bag), '--out', str(out))
    assert run.returncode == 0, run.stderr
    report = json.loads((out / 'report.json').read_text())
    measured, model = report['operating_point'], report['model']
    assert measured['profile'] == 'varying'
    assert model['speed'] == 'measured profile'
    assert model['seconds'] == pytest.approx(5.0, abs=0.3)
    # The model ran the same run-up, not a constant run at the median speed.
    assert model['operating_point']['min_speed_rpm'] == pytest.approx(700.0, rel=0.03)
    assert model['operating_point']['max_speed_rpm'] == pytest.approx(1400.0, rel=0.03)
    assert 'along the measured speed profile' in (out / 'report.html').read_text()
