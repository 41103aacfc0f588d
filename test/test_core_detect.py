"""Alarm semantics: thresholds, hysteresis, delays, gating, latching, baseline; sensor checks."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gerotor_ros.core.errors import ParameterError
from gerotor_ros.core.monitoring.alarms import AlarmRule, Level, RuleConfig
from gerotor_ros.core.monitoring.sensor_checks import SensorCheck, block_sensor_stats


def _rule(**kw):
    base = dict(name='gerotor/test', indicator='x', unit='', alert=10.0, danger=20.0, hysteresis=0.2,
                enter_delay_s=1.0, leave_delay_s=2.0)  # fmt: skip
    base.update(kw)
    return AlarmRule(RuleConfig(**base))


def _feed(rule, values, dt=0.25, speed=1000.0, t0=0.0):
    changes = []
    for k, v in enumerate(values):
        change = rule.update(t0 + k * dt, v, speed)
        if change is not None:
            changes.append((change.time_s, change.level))
    return changes


def test_alert_and_danger_are_entered_after_the_enter_delay():
    rule = _rule()
    # 12 from t = 0.5 s (alert), 25 from t = 3.0 s (danger).
    values = [5, 5] + [12] * 10 + [25] * 8
    changes = _feed(rule, values)
    assert changes == [(1.5, Level.WARN), (4.0, Level.ERROR)]


def test_a_value_swinging_between_alert_and_danger_is_above_the_alert_level_all_along():
    rule = _rule()
    # Alternating 12 (alert) and 25 (danger) every 0.25 s from t = 0.5 s: above the alert
    # level continuously, never above the danger level for 1 s.
    changes = _feed(rule, [5, 5] + [12, 25] * 6)
    assert changes == [(1.5, Level.WARN)]


def test_a_frame_without_the_indicator_breaks_a_rise_and_keeps_the_level():
    rule = _rule()
    nan = float('nan')
    # Above for 0.75 s, one missing value, above again for 0.75 s: no 1 s of evidence.
    assert _feed(rule, [15, 15, 15, 15, nan, 15, 15, 15, 15]) == []
    rule = _rule()
    changes = _feed(rule, [15] * 6 + [nan] * 12)  # WARN, then 3 s without values
    assert changes == [(1.0, Level.WARN)]
    assert rule.level == Level.WARN


def test_a_short_excursion_shorter_than_the_delay_raises_nothing():
    rule = _rule()
    assert _feed(rule, [5, 15, 15, 15, 5, 5, 15, 15, 5]) == []  # 0.75 s above: below the 1 s delay


def test_hysteresis_keeps_the_level_until_the_value_falls_below_threshold_times_one_minus_h():
    rule = _rule()
    _feed(rule, [12] * 8)
    assert rule.level == Level.WARN
    # 9 is below the alert (10) but above 10 * 0.8 = 8: stays WARN however long.
    assert _feed(rule, [9] * 20, t0=2.0) == []
    assert rule.level == Level.WARN
    # 7 is below 8: OK after the 2 s leave delay.
    assert _feed(rule, [7] * 12, t0=7.0) == [(9.0, Level.OK)]


def test_gating_outside_the_speed_range_returns_to_ok_after_the_leave_delay():
    rule = _rule(min_speed_rpm=1500.0)
    assert _feed(rule, [50] * 20, speed=1000.0) == []  # gated: never raised
    assert rule.gated and rule.level == Level.OK
    changes = _feed(rule, [50] * 8, speed=2000.0, t0=10.0)
    assert changes == [(11.0, Level.ERROR)]
    assert _feed(rule, [50] * 12, speed=1000.0, t0=12.0) == [(14.0, Level.OK)]
    assert not math.isnan(rule.value)


def test_latched_alarms_stay_until_acknowledged():
    rule = _rule(latch=True)
    _feed(rule, [25] * 8)
    assert rule.level == Level.ERROR
    assert _feed(rule, [1] * 40, t0=2.0) == []
    assert rule.level == Level.ERROR
    change = rule.acknowledge()
    assert change is not None and change.level == Level.OK and rule.level == Level.OK


def test_baseline_learning_judges_ratios_per_speed_bin():
    rule = _rule(alert=2.0, danger=4.0, baseline_s=2.0)
    # Learn: value 5 at 1000 rpm, 50 at 3000 rpm (2 s of data, alternating bins).
    for k in range(10):
        rule.update(k * 0.2, 5.0 if k % 2 else 50.0, 1000.0 if k % 2 else 3000.0)
    assert rule.learning and rule.level == Level.OK  # t = 1.8 s: still inside the 2 s
    # 60 at 3000 rpm is 1.2 x its baseline: OK; 12 at 1000 rpm is 2.4 x: alert.
    assert _feed(rule, [60] * 10, speed=3000.0, t0=3.0) == []
    assert _feed(rule, [12] * 10, speed=1000.0, t0=6.0) == [(7.0, Level.WARN)]
    assert rule.judged == pytest.approx(12 / 5)
    # An unlearned speed cannot be judged: no alarm there.
    fresh = _rule(alert=2.0, danger=4.0, baseline_s=1.0)
    _feed(fresh, [5] * 5, speed=1000.0)
    assert _feed(fresh, [100] * 10, speed=2000.0, t0=2.0) == []
    fresh.relearn()
    assert fresh.learning


@pytest.mark.parametrize(
    ('kw', 'message'),
    [
        ({'alert': 20.0, 'danger': 10.0}, 'thresholds need 0 < alert'),
        ({'hysteresis': 1.0}, 'hysteresis must be in'),
        ({'enter_delay_s': -1.0}, 'delays must be'),
        ({'min_speed_rpm': 3000.0, 'max_speed_rpm': 1000.0}, 'speed range is empty'),
    ],
)
def test_bad_rule_settings_are_rejected(kw, message):
    with pytest.raises(ParameterError, match=message):
        _rule(**kw)


def test_sensor_check_flags_flat_lines_and_clipping_after_consecutive_blocks():
    check = SensorCheck('accel_x', flat_threshold=1e-6, clip_level=100.0, blocks_to_fault=3)
    rng = np.random.default_rng(0)
    good = rng.standard_normal(1024)
    assert [check.update(good) for _ in range(5)] == [Level.OK] * 5
    flat = np.full(1024, 0.3)
    assert [check.update(flat) for _ in range(3)] == [Level.OK, Level.OK, Level.ERROR]
    assert 'flat line' in check.reason
    assert check.update(good) == Level.OK
    clipped = good.copy()
    clipped[:20] = 100.0
    assert [check.update(clipped) for _ in range(3)][-1] == Level.ERROR
    assert 'clipping' in check.reason


def _ringing_impacts(rng, fs, n, f_ring):
    """Band noise plus impacts ringing a housing mode (what a healthy or rattling pump makes)."""
    from scipy import signal as sps

    sos = sps.butter(4, [0.05 * fs, 0.4 * fs], btype='bandpass', fs=fs, output='sos')
    x = sps.sosfilt(sos, rng.standard_normal(n))
    t = np.arange(int(0.01 * fs)) / fs
    ring = 20.0 * np.exp(-0.02 * 2 * np.pi * f_ring * t) * np.sin(2 * np.pi * f_ring * t)
    for start in range(100, n - ring.size, 700):
        x[start : start + ring.size] += ring
    return x


@pytest.mark.parametrize(
    ('fs', 'f_ring'), [(25600.0, 6300.0), (51200.0, 4100.0), (51200.0, 12000.0)]
)
def test_ringing_and_band_noise_are_no_spikes_and_single_samples_are(fs, f_ring):
    rng = np.random.default_rng(1)
    x = _ringing_impacts(rng, fs, 8 * 1024, f_ring)
    stats = block_sensor_stats(x.reshape(8, 1024, 1), 1e9)
    assert np.all(stats[4] == 0)
    spiky = x.copy()
    at = [700, 2100, 5600]  # between impacts (a spike on a ringing is not isolated)
    spiky[at] += 8 * np.sqrt(np.mean(x**2)) * np.array([1, -1, 1])
    counts = block_sensor_stats(spiky.reshape(8, 1024, 1), 1e9)[4][:, 0]
    expected = np.zeros(8)
    for i in at:
        expected[i // 1024] += 1
    assert np.array_equal(counts, expected)


def test_repeated_spikes_are_a_sensor_fault_and_a_single_one_is_not():
    rng = np.random.default_rng(2)
    check = SensorCheck('accel_x', blocks_to_fault=3, spike_blocks=4)
    good = [rng.standard_normal(1024) for _ in range(30)]
    one = good[0].copy()
    one[500] += 40.0
    levels = [check.update(b) for b in [one, *good[1:20]]]
    assert levels == [Level.OK] * 20  # one interference pulse
    levels = []
    for k in range(20):
        block = good[k].copy()
        block[100 + 17 * k] += 40.0  # a spike in every block
        levels.append(check.update(block))
    # Four spiky blocks among the last 20, then fault_blocks of them in a row.
    assert levels.index(Level.ERROR) == 4 + 3 - 2
    assert 'spikes' in check.reason
    assert [check.update(b) for b in good[:20]][-1] == Level.OK
