"""Fault catalogue, ``daq/frames``: every malformed or mis-stamped block, by kind.

Each case names what a flaky driver or a wrong publisher sends; the block is refused with
a precise reason (counted per kind) or placed as the stream clock says, and the blocks
around it are analysed.
"""

from __future__ import annotations

import numpy as np
import pytest

from gerotor_ros.core.errors import SignalError
from gerotor_ros.core.monitoring.sequencer import Block, BlockSequencer, Rejected, Segment
from gerotor_ros.core.stream import ChannelInfo, StreamInfo

FS = 25600.0
N = 256
PERIOD_NS = round(N * 1e9 / FS)
T0 = 10**18
NAMES = ['accel_x', 'tach']


def _info(**kw) -> StreamInfo:
    base = dict(sample_rate_hz=FS, block_size=N, source='sim')
    base.update(kw)
    return StreamInfo(
        base['sample_rate_hz'], base['block_size'],
        (ChannelInfo('accel_x', 'm/s^2'), ChannelInfo('tach', 'V')), base['source'],
    )  # fmt: skip


def _message(**change):
    from sensor_msgs.msg import PointField

    from gerotor_ros.ros.frames import frames_message

    msg = frames_message(np.zeros((N, 2), np.float32), NAMES, T0, 'daq')
    for key, value in change.items():
        if key == 'field0':
            msg.fields[0] = PointField(**value)
        else:
            setattr(msg, key, value)
    return msg


MALFORMED = [
    pytest.param({'fields': []}, 'has no fields', id='no-fields'),
    pytest.param({'field0': dict(name='accel_x', offset=0, datatype=8, count=1)}, 'not FLOAT32', id='float64-field'),
    pytest.param({'field0': dict(name='accel_x', offset=2, datatype=7, count=1)}, 'not FLOAT32 at offset 0', id='bad-offset'),
    pytest.param({'field0': dict(name='accel_x', offset=0, datatype=7, count=3)}, 'not FLOAT32', id='count-3'),
    pytest.param({'is_bigendian': True}, 'little-endian', id='big-endian'),
    pytest.param({'height': 2}, 'height 1', id='height-2'),
    pytest.param({'point_step': 12}, 'point_step 4*channels', id='wrong-point-step'),
    pytest.param({'data': b'\x00' * 13}, 'expected 2048', id='short-data'),
    pytest.param({'width': N + 1}, 'expected 2056', id='width-beyond-data'),
]  # fmt: skip


@pytest.mark.parametrize(('change', 'reason'), MALFORMED)
def test_a_malformed_frames_message_is_refused_with_its_reason(change, reason):
    from gerotor_ros.ros.frames import frames_array

    with pytest.raises(SignalError, match=reason.replace('*', r'\*')):
        frames_array(_message(**change))


def _sequenced(stamps, data=None, names=NAMES):
    seq = BlockSequencer()
    seq.add_info(_info())
    events = []
    for k, stamp in enumerate(stamps):
        block = data[k] if data is not None else np.full((N, 2), float(k), np.float32)
        events += seq.add_block(stamp, names, block)
    return seq, events + seq.finish()


def _kinds(events):
    return [type(e).__name__ if not isinstance(e, Rejected) else e.kind for e in events]


STAMP_CASES = [
    pytest.param([0, 1, 1, 2], ['Block', 'Block', 'out-of-order block', 'Block'], id='duplicate'),
    pytest.param([0, 2, 1, 3], ['Block', 'Gap', 'Block', 'out-of-order block', 'Block'], id='swapped'),
    pytest.param([0, 1, 3, 4], ['Block', 'Block', 'Gap', 'Block', 'Block'], id='one-lost'),
    pytest.param([0, 1, 10**6, 2, 3, 4], ['Block', 'Block', 'outlier stamp', 'Block', 'Block', 'Block'], id='absurd-stamp'),
    pytest.param([0, 1, 400, 401, 402, 403], ['Block', 'Block', 'Gap', 'Block', 'Block', 'Block', 'Block'], id='clock-jump-forward'),
    pytest.param([200, 201, 100, 101, 102, 103], ['Block', 'Block', 'Segment', 'Block', 'Block', 'Block', 'Block'], id='clock-step-back'),
]  # fmt: skip


@pytest.mark.parametrize(('periods', 'kinds'), STAMP_CASES)
def test_stamp_faults_are_placed_as_the_stream_clock_says(periods, kinds):
    _, events = _sequenced([T0 + p * PERIOD_NS for p in periods])
    assert _kinds(events) == kinds
    assert all(np.isfinite(e.data).all() for e in events if isinstance(e, Block))


def test_a_jitter_of_a_fraction_of_a_sample_is_no_gap():
    # +-8 us around the clock (one sample is 39 us): the offsets from the first block stay
    # below half a sample.
    stamps = [T0 + k * PERIOD_NS + (k % 3 - 1) * 8_000 for k in range(20)]
    _, events = _sequenced(stamps)
    assert _kinds(events) == ['Block'] * 20


def test_wrong_channels_and_empty_blocks_are_malformed_and_the_stream_goes_on():
    seq = BlockSequencer()
    seq.add_info(_info())
    good = np.zeros((N, 2), np.float32)
    events = seq.add_block(T0, NAMES, good)
    events += seq.add_block(T0 + PERIOD_NS, ['tach', 'accel_x'], good)
    events += seq.add_block(T0 + PERIOD_NS, NAMES, np.zeros((0, 2), np.float32))
    events += seq.add_block(T0 + PERIOD_NS, NAMES, good)
    assert _kinds(events) == ['Block', 'malformed block', 'malformed block', 'Block']
    assert seq.rejected == {'malformed block': 2}


def test_a_flood_before_daq_info_is_held_up_to_the_limit_and_the_rest_refused_counted():
    seq = BlockSequencer(hold_limit=5)
    events = []
    for k in range(8):
        events += seq.add_block(T0 + k * PERIOD_NS, NAMES, np.zeros((N, 2), np.float32))
    assert _kinds(events) == ['block before daq/info'] * 3
    released = seq.add_info(_info())
    assert isinstance(released[0], Segment)
    assert [e.index for e in released if isinstance(e, Block)] == [0, N, 2 * N, 3 * N, 4 * N]
