"""Bad input to the newer tools: baselines, imports, a bag without a vibration channel.

Each case is one a user or a flaky lab set-up met (the reliability campaign): the tool
either does the right thing or refuses with one line and exit code 2, and leaves nothing
half-made that looks finished.
"""

from __future__ import annotations

import csv
import json
import subprocess
from pathlib import Path

import numpy as np
import pytest
import yaml
from conftest import BIN
from corpus import Case, write_case

from gerotor_ros.core.errors import ParameterError
from gerotor_ros.core.monitoring.alarms import AlarmRule, Level, RuleConfig
from gerotor_ros.core.monitoring.baseline import MIN_FRAMES, load_baseline

FS = 51200


def _gerotor(*args: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [str(BIN / 'gerotor'), *args], cwd=cwd, capture_output=True, text=True, timeout=600
    )


def _baseline_document(**row: float) -> dict:
    rows = [dict({'rpm_low': 600.0, 'rpm_high': 700.0, 'frames': 40, 'mean': 0.01, 'std': 0.002},
                 **row),
            {'rpm_low': 700.0, 'rpm_high': 800.0, 'frames': 40, 'mean': 0.01, 'std': 0.002}]  # fmt: skip
    return {
        'format': 'gerotor_ros baseline 1',
        'channel': 'accel_x',
        'bin_rpm': 100.0,
        'sources': [],
        'indicators': {'hf_cavitation_index': rows, 'hf_impact_index': [dict(rows[1])]},
    }


# ------------------------------------------------------------------------------ baselines


def test_outside_the_speeds_of_its_baseline_a_rule_judges_with_the_absolute_thresholds():
    rule = AlarmRule(RuleConfig('gerotor/cavitation', 'x', '', alert=0.06, danger=0.2,
                                enter_delay_s=0.0, baseline_alert=2.0, baseline_danger=4.0))  # fmt: skip
    rule.load_reference({6: 0.02, 7: 0.02})  # 600-800 rpm
    # 0.05 at 700 rpm is 2.5 x the healthy level: alert.
    change = rule.update(0.0, 0.05, 700.0)
    assert change is not None and change.level == Level.WARN and rule.relative
    # 0.5 at 2500 rpm: no healthy level there, 0.5 is above the absolute danger 0.2.
    change = rule.update(0.1, 0.5, 2500.0)
    assert change is not None and change.level == Level.ERROR and not rule.relative
    assert rule.thresholds == (0.06, 0.2)
    assert rule.baseline_frames == [1, 1]


def test_a_baseline_replay_at_other_speeds_raises_what_it_would_without_and_says_so(tmp_path):
    """A baseline learned at 700 rpm, a 2000 rpm bag with cavitation: still cavitation."""
    baseline = tmp_path / 'baseline.yaml'
    baseline.write_text(yaml.safe_dump(_baseline_document()))
    bag = write_case(Case('cavitation', 2000.0, seed=4, gain=20.0), tmp_path / 'bag')
    reports = {}
    for name, extra in (('plain', []), ('baseline', ['--baseline', str(baseline)])):
        done = _gerotor('replay', str(bag), '--out', str(tmp_path / name), '--model-seconds', '0',
                        *extra, cwd=tmp_path)  # fmt: skip
        assert done.returncode == 0, done.stderr
        reports[name] = json.loads((tmp_path / name / 'report.json').read_text())
    raised = {
        k: sorted({(a['name'], a['level']) for a in r['alerts']}) for k, r in reports.items()
    }
    assert ('gerotor/cavitation', 'ERROR') in raised['plain']
    assert raised['baseline'] == raised['plain']
    covered = reports['baseline']['baseline']
    assert covered['speeds_rpm'] == [[600.0, 800.0]]
    assert covered['frames']['cavitation']['absolute'] > 10
    assert covered['frames']['cavitation']['relative'] == 0
    assert 'baseline' not in reports['plain']
    assert any('covers 600-800 rpm' in p and 'absolute thresholds' in p
               for p in reports['baseline']['problems'])  # fmt: skip


@pytest.mark.parametrize(
    ('row', 'words'),
    [
        ({'mean': 0.0, 'std': 0.0}, 'mean and std are both 0'),
        ({'mean': -0.01}, 'mean: -0.01 is not a finite level >= 0'),
        ({'std': -1.0}, 'std: -1.0 is not a finite standard deviation'),
        ({'mean': float('nan')}, 'mean: nan is not'),
        ({'std': float('inf')}, 'std: inf is not'),
        ({'rpm_high': 600.0}, 'rpm_high: 600.0 is not a speed above rpm_low'),
        ({'rpm_low': -100.0}, 'rpm_low: -100.0 is not a speed >= 0'),
        ({'frames': 1}, f'frames: 1 is not a count of at least {MIN_FRAMES}'),
        ({'mean': 'high'}, "mean: 'high' is not"),
    ],
)
def test_an_impossible_number_in_a_baseline_file_is_refused_with_its_line(tmp_path, row, words):
    path = tmp_path / 'baseline.yaml'
    path.write_text(yaml.safe_dump(_baseline_document(**row), sort_keys=False))
    key = next(iter(row))
    line = next(i for i, text in enumerate(path.read_text().splitlines(), 1)
                if text.strip().startswith(f'{key}:') or f' {key}:' in text)  # fmt: skip
    with pytest.raises(ParameterError) as error:
        load_baseline(path)
    assert words in str(error.value)
    assert f'{path}:{line}:' in str(error.value)
    assert "indicator 'hf_cavitation_index', bin 1" in str(error.value)


def test_a_baseline_with_zero_width_bins_is_refused():
    document = _baseline_document()
    document['bin_rpm'] = 0
    with pytest.raises(ParameterError, match='bin_rpm: 0 is not a speed bin width > 0 rpm'):
        load_baseline_text(document)


def load_baseline_text(document: dict) -> None:
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / 'b.yaml'
        path.write_text(yaml.safe_dump(document))
        load_baseline(path)


def test_a_bad_baseline_file_stops_the_replay_and_the_detector_with_exit_code_2(tmp_path, launch):
    path = tmp_path / 'baseline.yaml'
    path.write_text(yaml.safe_dump(_baseline_document(std=-1.0), sort_keys=False))
    bag = write_case(Case('healthy', 700.0, seconds=2.0, seed=1), tmp_path / 'bag')
    done = _gerotor('replay', str(bag), '--out', str(tmp_path / 'r'), '--baseline', str(path),
                    cwd=tmp_path)  # fmt: skip
    assert done.returncode == 2 and 'std: -1.0 is not' in done.stderr, done.stderr
    assert not (tmp_path / 'r' / 'report.json').exists()
    node = launch('detector', '-p', f'baseline_file:={path}')
    assert node.wait(timeout=60) == 2
    assert 'std: -1.0 is not' in node.stderr


def test_gerotor_baseline_refuses_empty_bins_and_too_little_healthy_data(tmp_path):
    short = write_case(Case('healthy', 700.0, seconds=0.5, seed=2), tmp_path / 'short')
    for width, words in (('0', 'wider than 0 rpm'), ('-100', 'wider than 0 rpm')):
        done = _gerotor('baseline', str(short), '--out', str(tmp_path / 'b.yaml'),
                        '--bin-rpm', width, cwd=tmp_path)  # fmt: skip
        assert done.returncode == 2 and words in done.stderr, done.stderr
        assert 'Traceback' not in done.stderr
    done = _gerotor('baseline', str(short), '--out', str(tmp_path / 'b.yaml'), cwd=tmp_path)
    assert done.returncode == 2 and f'holds {MIN_FRAMES} frames' in done.stderr, done.stderr
    assert not (tmp_path / 'b.yaml').exists()


# -------------------------------------------------------------------------------- imports


def _wav(path: Path, seconds: float = 1.0, fmt: str = 'WAV') -> Path:
    import soundfile

    rng = np.random.default_rng(3)
    soundfile.write(str(path), 0.1 * rng.standard_normal((int(seconds * FS), 2)), FS,
                    format=fmt)  # fmt: skip
    return path


def _left_behind(tmp_path: Path) -> list[str]:
    return sorted(p.name for p in tmp_path.iterdir() if p.name.startswith(('bag', '.bag')))


def test_a_truncated_flac_fails_in_one_line_and_leaves_no_bag(tmp_path):
    full = _wav(tmp_path / 'full.flac', fmt='FLAC')
    cut = tmp_path / 'cut.flac'
    cut.write_bytes(full.read_bytes()[: full.stat().st_size // 2])
    done = _gerotor('bag', 'import', str(cut), '--out', str(tmp_path / 'bag'),
                    '--channel-map', 'accel_x:m/s^2:0', cwd=tmp_path)  # fmt: skip
    assert done.returncode == 2, done.stderr
    assert 'damaged or cut off after' in done.stderr and 'Traceback' not in done.stderr
    assert _left_behind(tmp_path) == []


def test_a_wav_cut_in_half_is_imported_with_a_warning(tmp_path):
    full = _wav(tmp_path / 'full.wav')
    cut = tmp_path / 'cut.wav'
    cut.write_bytes(full.read_bytes()[: full.stat().st_size // 2])
    done = _gerotor('bag', 'import', str(cut), '--out', str(tmp_path / 'bag'),
                    '--channel-map', 'accel_x:m/s^2:0', cwd=tmp_path)  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert 'warning' in done.stderr and 'the file was cut off' in done.stderr
    assert f'of the {FS} samples its header announces' in done.stderr


@pytest.mark.parametrize('bad', ['text', 'ragged'])
def test_a_csv_that_fails_half_way_leaves_no_bag(tmp_path, bad):
    path = tmp_path / 'rec.csv'
    with path.open('w', newline='') as handle:
        out = csv.writer(handle)
        out.writerow(['time_s', 'acc'])
        for k in range(5000):
            out.writerow([f'{k / FS:.9f}', f'{np.sin(k / 10):.6f}'])
        out.writerow([f'{5000 / FS:.9f}', 'n/a'] if bad == 'text' else [f'{5000 / FS:.9f}'])
        for k in range(5001, 6000):
            out.writerow([f'{k / FS:.9f}', '0.1'])
    done = _gerotor('bag', 'import', str(path), '--out', str(tmp_path / 'bag'),
                    '--channel-map', 'accel_x:m/s^2:acc', cwd=tmp_path)  # fmt: skip
    assert done.returncode == 2, done.stderr
    assert 'Traceback' not in done.stderr
    assert _left_behind(tmp_path) == []


@pytest.mark.parametrize('rate', ['-51200', 'nan', '1e300'])
def test_an_impossible_sample_rate_is_refused_by_the_import(tmp_path, rate):
    path = tmp_path / 'rec.csv'
    with path.open('w', newline='') as handle:
        out = csv.writer(handle)
        out.writerow(['acc'])
        for k in range(3000):
            out.writerow([f'{np.sin(k / 10):.6f}'])
    done = _gerotor('bag', 'import', str(path), '--out', str(tmp_path / 'bag'),
                    '--channel-map', 'accel_x:m/s^2:acc', '--sample-rate-hz', rate,
                    cwd=tmp_path)  # fmt: skip
    assert done.returncode == 2, done.stderr
    assert 'sample rate' in done.stderr.lower() or 'sample_rate_hz' in done.stderr
    assert _left_behind(tmp_path) == []


# ------------------------------------------------------------------- replay without vibration


def test_a_tach_only_bag_gets_a_report_that_says_what_it_could_not_analyse(tmp_path):
    import soundfile

    t = np.arange(2 * FS) / FS
    tach = np.where((t * 700 / 60) % 1 < 0.03, 0.9, 0.0)
    soundfile.write(str(tmp_path / 'tach.wav'), tach, FS, subtype='PCM_24')
    done = _gerotor('bag', 'import', str(tmp_path / 'tach.wav'), '--out', str(tmp_path / 'bag'),
                    '--channel-map', 'tach:V:0:5.0', cwd=tmp_path)  # fmt: skip
    assert done.returncode == 0, done.stderr
    for extra in ([], ['--diagnose']):
        out = tmp_path / f'rep{len(extra)}'
        done = _gerotor('replay', str(tmp_path / 'bag'), '--out', str(out), '--model-seconds',
                        '0', *extra, cwd=tmp_path)  # fmt: skip
        assert done.returncode == 0, done.stderr
        report = json.loads((out / 'report.json').read_text())
        assert any('no vibration or sound channel to analyse (channels: tach)' in p
                   for p in report['problems'])  # fmt: skip
        assert (out / 'report.html').is_file() and (out / 'timeline.png').is_file()
        assert not (out / 'spectra.png').exists()
        assert 'spectra.png' not in done.stdout


def test_a_csv_whose_clock_steps_back_is_refused_with_the_line(tmp_path):
    path = tmp_path / 'rec.csv'
    with path.open('w', newline='') as handle:
        out = csv.writer(handle)
        out.writerow(['time_s', 'acc'])
        for k in list(range(3000)) + list(range(3000)):  # the clock restarts at line 3002
            out.writerow([f'{k / FS:.9f}', f'{np.sin(k / 10):.6f}'])
    done = _gerotor('bag', 'import', str(path), '--out', str(tmp_path / 'bag'),
                    '--channel-map', 'accel_x:m/s^2:acc', cwd=tmp_path)  # fmt: skip
    assert done.returncode == 2, done.stderr
    assert 'line 3002: time_s 0 does not increase' in done.stderr
    assert _left_behind(tmp_path) == []


@pytest.mark.parametrize('scale', ['nan', 'inf', '0'])
def test_a_channel_scale_that_would_make_every_frame_useless_is_refused(tmp_path, scale):
    wav = _wav(tmp_path / 'rec.wav')
    done = _gerotor('bag', 'import', str(wav), '--out', str(tmp_path / 'bag'),
                    '--channel-map', f'accel_x:m/s^2:0:{scale}', cwd=tmp_path)  # fmt: skip
    assert done.returncode == 2 and 'scale must be a finite number' in done.stderr, done.stderr
    assert _left_behind(tmp_path) == []


def test_a_mat_file_whose_variable_is_not_numeric_is_refused_in_one_line(tmp_path):
    from scipy.io import savemat

    savemat(str(tmp_path / 'rec.mat'), {'fs': FS, 'data': 'not samples'})
    done = _gerotor('bag', 'import', str(tmp_path / 'rec.mat'), '--out', str(tmp_path / 'bag'),
                    '--channel-map', 'accel_x:m/s^2:data', cwd=tmp_path)  # fmt: skip
    assert done.returncode == 2, done.stderr
    assert "variable 'data'" in done.stderr and 'Traceback' not in done.stderr


def test_an_empty_wav_is_refused_and_leaves_no_bag(tmp_path):
    wav = _wav(tmp_path / 'empty.wav', seconds=0.0)
    done = _gerotor('bag', 'import', str(wav), '--out', str(tmp_path / 'bag'),
                    '--channel-map', 'accel_x:m/s^2:0', cwd=tmp_path)  # fmt: skip
    assert done.returncode == 2 and 'no samples to import' in done.stderr, done.stderr
    assert _left_behind(tmp_path) == []


# -------------------------------------------------------------------- angle source by data


@pytest.mark.parametrize('label', ['cavitation', 'backlash'])
def test_an_encoder_topic_without_readings_gives_way_to_the_tacholess_angle(tmp_path, label):
    """A recorder subscribed to an encoder that never published, and no tach: the data decide."""
    from corpus import judge

    from gerotor_ros.bag.replay import replay_bag
    from gerotor_ros.bag.store import topic_types
    from gerotor_ros.core.monitoring.config import MonitoringParams

    case = Case(label, 2000.0, seed=21, gain=3.0)
    bag = write_case(case, tmp_path / 'bag', tach=False, empty_encoder_topic=True)
    assert '/gerotor/encoder/joint_states' in topic_types(bag)
    result, _ = replay_bag(bag)
    assert result.angle['source'] == 'tacholess'
    assert 'encoder gave no reading for 2 s of data' in result.angle['reason']
    assert any('angle source encoder -> tacholess' in p for p in result.problems)
    right, _, reason = judge(case, result.alerts)
    assert right, reason
    # The speed the tacholess line gives, within 1 % of the truth.
    speeds = [s for _, s in result.speeds]
    assert speeds and abs(np.median(speeds) - 2000.0) < 20.0
    # As good as being told: the same alerts with angle_source tacholess.
    told, _ = replay_bag(bag, params=MonitoringParams().with_tsa(angle_source='tacholess'))
    assert {a['name'] for a in told.alerts} == {a['name'] for a in result.alerts}


def test_an_encoder_that_publishes_keeps_the_angle(tmp_path):
    """The fall-back is no hair trigger: readings every 2 ms keep the encoder as the source."""
    from bagtools import write_rig_bag

    from gerotor_ros.bag.replay import replay_bag
    from gerotor_ros.core.model.params import ModelParams
    from gerotor_ros.core.model.profile import SpeedProfile
    from gerotor_ros.core.rig.sensors import SensorParams
    from gerotor_ros.core.rig.simulated import SimulatedRig

    rig = SimulatedRig(ModelParams.from_mapping(), SensorParams(), SpeedProfile(1200.0),
                       ['accel_x'], 1024, 0)  # fmt: skip
    bag = write_rig_bag(rig, 4.0, tmp_path / 'bag', encoder_rate_hz=500.0)
    result, _ = replay_bag(bag)
    assert result.angle['source'] == 'encoder', result.angle
    assert not any('angle source' in p for p in result.problems)
    assert abs(np.median([s for _, s in result.speeds]) - 1200.0) < 5.0


def test_a_gap_longer_than_the_silence_limit_does_not_pass_over_a_working_encoder():
    """The silence of an angle source counts from the last restart, not across a gap."""
    from gerotor_ros.core.monitoring.sequencer import Gap
    from gerotor_ros.core.monitoring.tsa_processor import ANGLE_SILENCE_S, TsaProcessor
    from gerotor_ros.core.stream import ChannelInfo, StreamInfo

    info = StreamInfo(51200.0, 1024, (ChannelInfo('accel_x', 'm/s^2'),), 'file')
    tsa = TsaProcessor({'channels': ['accel_x']}, info, encoder_available=True)
    assert tsa.source == 'encoder' and tsa.auto
    rpm = 1200.0

    def run(first: int, blocks: int) -> None:
        for k in range(first, first + blocks):
            index = k * 1024
            tsa.add_block(index, np.zeros((1024, 1)))
            t = (index + 1023) / 51200.0
            tsa.add_encoder(t, 2 * np.pi * rpm / 60 * t)

    run(0, 100)  # 2 s of data with readings
    tsa.gap(Gap(100 * 1024, 4 * 51200))  # 4 s lost, longer than the limit
    assert 4.0 > ANGLE_SILENCE_S
    run(100 + 200, 100)
    assert tsa.source == 'encoder' and tsa.take_notes() == []


def test_a_csv_with_a_header_only_says_it_holds_no_samples(tmp_path):
    path = tmp_path / 'rec.csv'
    path.write_text('time_s,acc\n')
    done = _gerotor('bag', 'import', str(path), '--out', str(tmp_path / 'bag'),
                    '--channel-map', 'accel_x:m/s^2:acc', cwd=tmp_path)  # fmt: skip
    assert done.returncode == 2, done.stderr
    assert '0 row(s) of samples: nothing to import' in done.stderr
    assert 'Warning' not in done.stderr and _left_behind(tmp_path) == []
