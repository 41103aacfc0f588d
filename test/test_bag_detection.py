"""Alerts on data sim_rig did not make: the independent corpus of ``test/corpus.py``.

Every case is written as a contract bag by a second, simple generator (mesh and shaft tones,
a structural floor, random chamber-locked bursts, repeating ringing impacts, flat and
clipped sensors; speeds 700-3000 rpm and ramps, gains 0.01-100, seeds, another gear train
and 25.6 kHz) and replayed with the default parameters. A case is right when every alert
that should rise starts within [-0.5, +3] s of the fault's onset and no other alert rises.
``bench/bench_detection.py`` runs the whole corpus and prints the confusion matrix.
"""

from __future__ import annotations

import pytest
from corpus import Case, corpus, judge, write_case

from gerotor_ros.bag.replay import replay_bag


@pytest.mark.parametrize('case', corpus(), ids=lambda c: c.name)
def test_each_condition_raises_its_own_alert_and_no_other(tmp_path, case):
    result, _ = replay_bag(write_case(case, tmp_path / 'bag'))
    right, delays, reason = judge(case, result.alerts)
    assert right, reason
    assert all(d <= 3.0 for d in delays.values())


def test_a_sensor_gain_from_0_01_to_100_changes_no_alert_decision(tmp_path):
    decisions = []
    for gain in (0.01, 0.3, 1.0, 7.0, 100.0):
        case = Case('cavitation', 2000.0, gain=gain, seed=5)
        result, _ = replay_bag(write_case(case, tmp_path / f'g{gain}'))
        decisions.append(sorted({(a['name'], a['level']) for a in result.alerts}))
    assert decisions[0] == [('gerotor/cavitation', 'ERROR'), ('gerotor/cavitation', 'WARN')]
    assert all(d == decisions[0] for d in decisions)


def test_a_flat_sensor_is_a_sensor_fault_named_in_the_report_and_the_replay_goes_on(tmp_path):
    case = Case('flat', 1500.0, seed=9)
    result, _ = replay_bag(write_case(case, tmp_path / 'bag'))
    assert [(a['name'], a['level']) for a in result.alerts] == [
        ('gerotor/sensor/accel_x', 'ERROR')
    ]
    assert any('sensor fault on accel_x' in p and 'flat line' in p for p in result.problems)
    # The frames before the fault were analysed, with their speed.
    assert result.speeds and abs(result.speeds[0][1] - 1500.0) < 2.0


def test_clipping_at_a_third_of_the_peak_is_found_at_any_gain(tmp_path):
    for gain in (0.01, 100.0):
        case = Case('clipped', 2200.0, gain=gain, seed=11)
        result, _ = replay_bag(write_case(case, tmp_path / f'g{gain}'))
        (alert,) = result.alerts
        assert alert['name'] == 'gerotor/sensor/accel_x' and alert['level'] == 'ERROR'
        assert abs(alert['start_s'] - case.onset_s) < 0.2
        assert any('flat tops' in p for p in result.problems)


def test_a_baseline_learned_from_healthy_bags_sets_relative_thresholds(tmp_path):
    import json
    import subprocess

    import yaml
    from conftest import BIN

    healthy = [write_case(Case('healthy', rpm, seed=s), tmp_path / f'h{s}')
               for s, rpm in ((1, 1950.0), (2, 2150.0))]  # fmt: skip
    baseline = tmp_path / 'baseline.yaml'
    done = subprocess.run([str(BIN / 'gerotor'), 'baseline', *map(str, healthy), '--out', str(baseline)],
                          capture_output=True, text=True)  # fmt: skip
    assert done.returncode == 0, done.stderr
    document = yaml.safe_load(baseline.read_text())
    bins = {r['rpm_low'] for r in document['indicators']['hf_cavitation_index']}
    assert bins == {1900.0, 2100.0} and document['channel'] == 'accel_x'
    for label, seed, expected in (('healthy', 3, []), ('cavitation', 4, ['gerotor/cavitation'])):
        bag = write_case(Case(label, 2000.0, seed=seed, gain=20.0), tmp_path / label)
        out = tmp_path / f'rep_{label}'
        done = subprocess.run([str(BIN / 'gerotor'), 'replay', str(bag), '--out', str(out),
                               '--model-seconds', '0', '--baseline', str(baseline)],
                              capture_output=True, text=True)  # fmt: skip
        assert done.returncode == 0, done.stderr
        report = json.loads((out / 'report.json').read_text())
        assert sorted({a['name'] for a in report['alerts']}) == expected, report['alerts']
    bad = tmp_path / 'bad.yaml'
    bad.write_text('format: something else\n')
    done = subprocess.run([str(BIN / 'gerotor'), 'replay', str(healthy[0]), '--out', str(tmp_path / 'x'),
                           '--baseline', str(bad)], capture_output=True, text=True)  # fmt: skip
    assert done.returncode == 2 and 'not a baseline file' in done.stderr
