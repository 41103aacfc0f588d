"""The one monitoring layer: block sequencer, processors and parameters from files."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gerotor_ros.core.errors import ParameterError
from gerotor_ros.core.monitoring.alarm_processor import AlarmProcessor
from gerotor_ros.core.monitoring.alarms import Level
from gerotor_ros.core.monitoring.band_processor import BandProcessor
from gerotor_ros.core.monitoring.sequencer import (
    Block,
    BlockSequencer,
    Gap,
    Rejected,
    Segment,
)
from gerotor_ros.core.signal.bands import band_levels
from gerotor_ros.core.stream import ChannelInfo, StreamInfo
from gerotor_ros.specs import monitoring_params, node_params

FS = 51200.0
T0 = 1_700_000_000 * 10**9
NAMES = ['accel_x', 'tach']


def _info(fs: float = FS, names=NAMES) -> StreamInfo:
    return StreamInfo(fs, 1024, tuple(ChannelInfo(n, 'm/s^2') for n in names), 'file')


def _stamp(index: int, fs: float = FS) -> int:
    return T0 + round(index * 1e9 / fs)


def _block(n: int = 1024, value: float = 1.0) -> np.ndarray:
    return np.full((n, len(NAMES)), value, dtype=np.float32)


def _kinds(events) -> list[str]:
    return [type(e).__name__ for e in events]


def test_stamps_map_to_sample_indices_and_a_late_block_is_a_gap_of_the_missing_samples():
    seq = BlockSequencer()
    assert _kinds(seq.add_info(_info())) == ['Segment']
    (first,) = seq.add_block(_stamp(0), NAMES, _block())
    assert isinstance(first, Block) and (first.index, first.stamp_ns) == (0, _stamp(0))
    events = seq.add_block(_stamp(1024), NAMES, _block())
    assert isinstance(events[0], Block) and events[0].index == 1024
    events = seq.add_block(_stamp(4096), NAMES, _block())  # blocks 2 and 3 lost
    assert events[0] == Gap(2048, 2048)
    assert isinstance(events[1], Block) and events[1].index == 4096
    assert (seq.blocks, seq.gaps, seq.missing_samples) == (3, 1, 2048)
    assert seq.index_to_ns(4096) == _stamp(4096)


def test_a_stamp_jitter_below_half_a_sample_is_no_gap():
    seq = BlockSequencer()
    seq.add_info(_info())
    seq.add_block(_stamp(0), NAMES, _block())
    events = seq.add_block(_stamp(1024) + 9_000, NAMES, _block())  # 9 us late: 0.46 sample
    assert _kinds(events) == ['Block'] and events[0].index == 1024


def test_out_of_order_duplicate_nan_and_foreign_blocks_are_rejected_with_their_kind():
    seq = BlockSequencer()
    seq.add_info(_info())
    seq.add_block(_stamp(0), NAMES, _block())
    seq.add_block(_stamp(1024), NAMES, _block())
    (dup,) = seq.add_block(_stamp(1024), NAMES, _block())
    assert isinstance(dup, Rejected) and dup.kind == 'out-of-order block'
    bad = _block()
    bad[3, 0] = np.nan
    # NaN in one channel: the block goes on with that column zeroed and named invalid.
    notice, block = seq.add_block(_stamp(2048), NAMES, bad)
    assert notice.kind == 'NaN/inf channel' and notice.channels == ('accel_x',)
    assert '1 NaN/inf samples in accel_x' in notice.reason
    assert block.invalid == ('accel_x',) and block.data[3, 0] == 0.0 and bad[3, 0] != 0.0
    (foreign,) = seq.add_block(_stamp(3072), ['accel_y', 'tach'], _block())
    assert foreign.kind == 'malformed block'
    # NaN in every channel: dropped, and the next good block starts after a gap of its length.
    (nan,) = seq.add_block(_stamp(3072), NAMES, np.full_like(_block(), np.nan))
    assert nan.kind == 'NaN/inf block' and 'every channel' in nan.reason
    events = seq.add_block(_stamp(4096), NAMES, _block())
    assert events[0] == Gap(3072, 1024)
    assert seq.rejected == {
        'out-of-order block': 1,
        'NaN/inf channel': 1,
        'malformed block': 1,
        'NaN/inf block': 1,
    }


def test_blocks_before_the_stream_description_are_held_then_released_in_order():
    seq = BlockSequencer(hold_limit=3)
    for k in range(3):
        assert seq.add_block(_stamp(1024 * k), NAMES, _block(value=k)) == []
    (dropped,) = seq.add_block(_stamp(3072), NAMES, _block(value=3))
    assert dropped.kind == 'block before daq/info'
    events = seq.add_info(_info())
    assert _kinds(events) == ['Segment', 'Block', 'Block', 'Block']
    assert [e.index for e in events[1:]] == [0, 1024, 2048]
    assert [float(e.data[0, 0]) for e in events[1:]] == [0.0, 1.0, 2.0]
    assert seq.rejected == {'block before daq/info': 1}


def test_the_same_description_again_changes_nothing_and_a_new_one_starts_a_segment():
    seq = BlockSequencer()
    seq.add_info(_info())
    seq.add_block(_stamp(0), NAMES, _block())
    assert seq.add_info(_info()) == []  # a latched topic delivered twice
    assert seq.add_block(_stamp(1024), NAMES, _block())[0].index == 1024
    (segment,) = seq.add_info(_info(fs=25600.0))
    assert isinstance(segment, Segment) and segment.number == 2
    # Indices restart at the segment's first block, at its own rate.
    events = seq.add_block(T0 + 10**9, NAMES, _block())
    assert _kinds(events) == ['Block'] and events[0].index == 0
    assert seq.add_block(T0 + 10**9 + round(1024 / 25600 * 1e9), NAMES, _block())[0].index == 1024


def test_placing_lengths_only_gives_the_gaps_of_placing_the_blocks():
    stamps = [0, 1024, 2048, 5120, 6144, 6144, 9000]
    full, counted = BlockSequencer(), BlockSequencer()
    full.add_info(_info())
    counted.add_info(_info())
    gaps_full, gaps_counted = [], []
    for index in stamps:
        gaps_full += [
            e for e in full.add_block(_stamp(index), NAMES, _block()) if isinstance(e, Gap)
        ]
        gaps_counted += [e for e in counted.place(_stamp(index), 1024) if isinstance(e, Gap)]
    assert gaps_full == gaps_counted == [Gap(3072, 2048), Gap(7168, 1832)]
    assert full.rejected == counted.rejected == {'out-of-order block': 1}


def test_band_processor_frames_equal_band_levels_of_the_whole_stream_and_are_alone_per_channel():
    rng = np.random.default_rng(1)
    names = ['accel_x', 'accel_y', 'mic', 'tach']
    info = StreamInfo(FS, 1024, tuple(ChannelInfo(n, 'Pa' if n == 'mic' else 'm/s^2')
                                      for n in names), 'file')  # fmt: skip
    x = rng.standard_normal((int(FS), 4)).astype(np.float32)
    params = node_params('band_rms')
    together = BandProcessor(params, info)
    alone = BandProcessor(params, info, channels=['accel_y'])
    out, out_alone = [], []
    sizes = rng.integers(100, 2500, 40)  # about 1 s of the 1 s stream: stop at its end
    start = 0
    for n in sizes:
        n = min(int(n), x.shape[0] - start)
        out += together.add_block(start, x[start : start + n])
        out_alone += alone.add_block(start, x[start : start + n])
        start += int(n)
    frame = together.frame
    accel_y = [o for o in out if o.channel == 'accel_y']
    assert len(accel_y) == len(out_alone) == start // frame
    for a, b in zip(accel_y, out_alone):
        assert a.values == b.values  # the same numbers whichever channels share the frame
    bands = together.bands
    for o in accel_y[:3]:
        ref = band_levels(x[o.start_index : o.start_index + frame, 1].astype(float), FS, bands)
        assert o.values['rms_overall'] == pytest.approx(ref.values['overall'][0], rel=1e-12)
        assert o.values['rms2'] == pytest.approx(ref.values['rms2'][0], rel=1e-12)
    mic = next(o for o in out if o.channel == 'mic')
    assert 'dba' in mic.values and together.topic_names('mic')[-1] == 'dba'
    assert together.topic_names('accel_x')[:3] == ['rms_overall_m_s2', 'rms1_m_s2', 'rms2_m_s2']
    assert 'tach' not in together.channels


def test_sensor_checks_on_joined_blocks_decide_as_block_by_block():
    info = _info(names=['accel_x', 'accel_y'])
    params = dict(node_params('detector'), clip_level=4.0)
    rng = np.random.default_rng(2)
    blocks = [rng.standard_normal((256, 2)).astype(np.float32) for _ in range(12)]
    for k in (3, 4, 5, 6):
        blocks[k][:, 0] = 0.25  # accel_x flat for four blocks
    for k in (8, 9, 10):
        blocks[k][:20, 1] = 4.0  # accel_y clipped for three blocks
    one = AlarmProcessor(params, info)
    joined = AlarmProcessor(params, info)
    singles = [(k, c) for k, b in enumerate(blocks) for c in one.add_block(b)]
    batched = joined.add_blocks(np.concatenate(blocks), 256)
    assert [(k, c.channel, c.level) for k, c in singles] == [
        (k, c.channel, c.level) for k, c in batched
    ]
    assert [(c.channel, c.level) for _, c in singles] == [
        ('accel_x', Level.ERROR), ('accel_x', Level.OK), ('accel_y', Level.ERROR),
        ('accel_y', Level.OK),
    ]  # fmt: skip
    assert 'flat line' in singles[0][1].reason and 'clipping' in singles[2][1].reason


def test_monitoring_params_read_the_nodes_sections_of_several_files_later_files_winning(tmp_path):
    first = tmp_path / 'rig.yaml'
    first.write_text(
        '/**/tsa:\n  ros__parameters:\n    channels: [accel_z]\n    teeth: [23, 40, 30]\n'
        '/**/detector:\n  ros__parameters:\n    cavitation: {alert: 2.0, danger: 4.0}\n'
        '/**/sim_rig:\n  ros__parameters:\n    input_speed_rpm: 900.0\n'
    )
    second = tmp_path / 'override.yaml'
    second.write_text('/**/tsa:\n  ros__parameters:\n    channels: [accel_x]\n')
    params = monitoring_params([first, second])
    assert params.tsa['channels'] == ['accel_x'] and params.tsa['teeth'] == [23, 40, 30]
    assert params.detector['cavitation.alert'] == 2.0
    assert params.band_rms == node_params('band_rms')
    bad = tmp_path / 'bad.yaml'
    bad.write_text('/**/tsa:\n  ros__parameters:\n    frame_s: -1.0\n')
    with pytest.raises(ValueError, match="'frame_s'"):
        monitoring_params([bad])


def test_a_baseline_file_holds_the_healthy_statistics_and_rules_judge_ratios_to_it(tmp_path):
    from gerotor_ros.core.monitoring.alarms import AlarmRule, RuleConfig
    from gerotor_ros.core.monitoring.baseline import BaselineLearner, load_baseline

    rng = np.random.default_rng(4)
    values = rng.normal(0.02, 0.004, 500)
    learner = BaselineLearner('accel_x', 100.0)
    for v in values:
        learner.add(1250.0, {'speed_rpm': 1250.0, 'hf_cavitation_index': float(v)})
    learner.add(float('nan'), {'hf_cavitation_index': 9.0})  # no speed: not learned
    learner.write(tmp_path / 'b.yaml')
    baseline = load_baseline(tmp_path / 'b.yaml')
    level = baseline.levels['hf_cavitation_index'][12]
    assert level == pytest.approx(values.mean() + 3 * values.std(), rel=1e-9)
    rule = AlarmRule(RuleConfig('gerotor/cavitation', 'hf_cavitation_index', '', 0.12, 0.3,
                                enter_delay_s=0.0, baseline_alert=2.0, baseline_danger=4.0))  # fmt: skip
    rule.load_reference(baseline.levels['hf_cavitation_index'])
    assert rule.update(0.0, 1.5 * level, 1250.0) is None  # 1.5 x healthy: OK
    change = rule.update(0.3, 2.5 * level, 1320.0)  # neighbouring bin: judged, WARN
    assert change is not None and change.level == Level.WARN
    assert rule.judged == pytest.approx(2.5)
    assert rule.status_values()['alert_ratio'] == 2.0
    # A speed never learned: judged against the absolute thresholds (0.12, 0.3), as without
    # a baseline file; a baseline never switches detection off.
    change = rule.update(0.6, 10 * level, 1600.0)
    assert rule.judged == pytest.approx(10 * level) and not rule.relative
    assert change is not None and change.level == Level.ERROR  # 10 x 0.032 > 0.3
    assert rule.baseline_frames == [2, 1]


def _run(seq, stamps, n=1024):
    events = []
    for stamp in stamps:
        events += seq.add_block(stamp, NAMES, _block(n))
    return events


def test_a_single_absurd_stamp_is_an_outlier_not_the_new_clock():
    seq = BlockSequencer()
    seq.add_info(_info())
    stamps = [_stamp(1024 * k) for k in range(5)]
    stamps.insert(3, (2**31 - 1) * 10**9)  # one block stamped in 2038
    events = _run(seq, stamps) + seq.finish()
    blocks = [e for e in events if isinstance(e, Block)]
    assert [b.index for b in blocks] == [0, 1024, 2048, 3072, 4096]
    assert not [e for e in events if isinstance(e, Gap)]
    assert seq.rejected == {'outlier stamp': 1}


def test_a_backward_clock_step_confirmed_by_the_next_blocks_starts_a_segment_dropping_nothing():
    seq = BlockSequencer()
    seq.add_info(_info())
    before = [_stamp(1024 * k) for k in range(10)]
    after = [before[-1] - 2 * 10**9 + k * round(1024 * 1e9 / FS) for k in range(6)]  # 2 s back
    events = _run(seq, before + after)
    blocks = [e for e in events if isinstance(e, Block)]
    assert len(blocks) == 16 and seq.rejected == {}
    segments = [e for e in events if isinstance(e, Segment)]
    assert [s.number for s in segments] == [2]
    assert [b.index for b in blocks[10:]] == [1024 * k for k in range(6)]


def test_a_long_forward_jump_followed_by_the_stream_is_a_gap_after_confirmation():
    seq = BlockSequencer()
    seq.add_info(_info())
    stamps = [_stamp(1024 * k) for k in range(4)] + [
        _stamp(1024 * k + 10 * 51200) for k in range(4, 9)
    ]
    events = _run(seq, stamps)
    gaps = [e for e in events if isinstance(e, Gap)]
    assert gaps == [Gap(4096, 10 * 51200)]
    assert len([e for e in events if isinstance(e, Block)]) == 9
    # Stamps and lengths only (the recorder, bag info) give the same decisions.
    counter = BlockSequencer()
    counter.add_info(_info())
    counted = [e for s in stamps for e in counter.place(s, 1024)]
    assert [e for e in counted if isinstance(e, Gap)] == gaps


def test_stream_descriptions_are_checked_as_a_whole():
    import json

    from gerotor_ros.core.errors import SignalError

    good = {'sample_rate_hz': 51200.0, 'block_size': 1024, 'source': 'file',
            'channels': [{'name': 'accel_x', 'unit': 'm/s^2'}]}  # fmt: skip
    for change, message in (
        ({'sample_rate_hz': 1e-300}, 'sample_rate_hz must be a number in'),
        ({'sample_rate_hz': 1e300}, 'sample_rate_hz must be a number in'),
        ({'sample_rate_hz': True}, 'sample_rate_hz must be a number in'),
        ({'block_size': 0}, 'block_size must be an integer'),
        (
            {'channels': [{'name': 'accel-x', 'unit': 'm/s^2'}]},
            "channel name 'accel-x' is not valid",
        ),
        ({'channels': [{'name': '../etc', 'unit': 'm/s^2'}]}, 'is not valid'),
        ({'channels': [{'name': 'a;rm -rf ~', 'unit': 'V'}]}, 'is not valid'),
    ):
        with pytest.raises(SignalError, match=message):
            StreamInfo.from_json(json.dumps({**good, **change}))
    seq = BlockSequencer()
    (rejected,) = seq.add_info_json(json.dumps({**good, 'sample_rate_hz': 1e-300}))
    assert rejected.kind == 'bad daq/info' and seq.info is None


def test_typed_settings_have_one_field_per_spec_parameter_and_read_the_values():
    """The typed settings are checked against the specs, not kept in step by hand."""
    import dataclasses

    from gerotor_ros.core.monitoring.config import (
        BAND_RMS_SPECS,
        DETECTOR_SPECS,
        RULES,
        TSA_SPECS,
        BandSettings,
        DetectorSettings,
        TsaSettings,
    )

    def fields(cls):
        return {f.name for f in dataclasses.fields(cls)}

    assert fields(TsaSettings) == set(TSA_SPECS.names())
    assert fields(BandSettings) == set(BAND_RMS_SPECS.names())
    own = {n for n in DETECTOR_SPECS.names() if '.' not in n}
    assert fields(DetectorSettings) == own | {'rules'}
    assert {n.split('.')[0] for n in DETECTOR_SPECS.names() if '.' in n} == set(RULES)

    tsa = TsaSettings.of(node_params('tsa') | {'speed_rpm': 1500.0, 'channels': ['mic']})
    assert tsa.speed_rpm == 1500.0 and tsa.channels == ('mic',) and tsa.teeth == (36, 31, 24)
    assert TsaSettings.of(tsa) is tsa
    band = BandSettings.of({'band_split_hz': 2500.0})
    assert band.band_split_hz == 2500.0 and band.extra_bands_hz == (3000.0, 8000.0)
    detector = DetectorSettings.of({'cavitation.alert': 0.1, 'max_sound_pa': 100.0})
    assert detector.rules['cavitation'].alert == 0.1
    assert detector.max_level('Pa') == 100.0 and detector.max_level('V') == math.inf
    with pytest.raises(ParameterError, match='band_split_hz'):
        BandSettings.of({'band_split_hz': -1.0})
    with pytest.raises(ParameterError, match='cavitation'):
        DetectorSettings.of({'cavitation.alert': 0.5, 'cavitation.danger': 0.2})
