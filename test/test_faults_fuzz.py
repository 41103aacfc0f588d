"""Fault catalogue, fuzzing: whatever arrives, the parsers answer or refuse with a reason.

Property-based (hypothesis), derandomized and with bounded example counts so that CI runs
the same examples every time in a few seconds. The properties: ``daq/info`` and
``daq/frames`` parsing either give a valid description / block or raise ``SignalError``;
the sequencer never raises and only passes finite, ordered blocks; a mutated bag is read,
recovered or refused with ``BagError``, never with another exception.
"""

from __future__ import annotations

import json
import math
import shutil

import numpy as np
import pytest
from bagtools import synthetic_stream, write_bag
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from gerotor_ros.bag.errors import BagError
from gerotor_ros.bag.replay import replay_bag
from gerotor_ros.core.errors import SignalError
from gerotor_ros.core.monitoring.sequencer import Block, BlockSequencer, Gap, Rejected, Segment
from gerotor_ros.core.stream import SAMPLE_RATE_RANGE_HZ, StreamInfo

FUZZ = settings(
    max_examples=150, derandomize=True, deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)  # fmt: skip

VALID_INFO = {
    'sample_rate_hz': 51200.0,
    'block_size': 1024,
    'source': 'sim',
    'channels': [{'name': 'accel_x', 'unit': 'm/s^2'}, {'name': 'tach', 'unit': 'V'}],
}

_scalars = st.one_of(
    st.none(), st.booleans(), st.integers(-(2**70), 2**70),
    st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=12),
)  # fmt: skip
_values = st.recursive(
    _scalars,
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=8), inner, max_size=4),
    max_leaves=10,
)  # fmt: skip


@st.composite
def _mutated_info(draw) -> str:
    """A valid description with some keys replaced, removed or added."""
    doc = json.loads(json.dumps(VALID_INFO))
    for key in draw(st.lists(st.sampled_from(sorted(doc) + ['extra', 'gear_teeth']), max_size=3)):
        action = draw(st.sampled_from(['replace', 'delete']))
        if action == 'delete':
            doc.pop(key, None)
        else:
            doc[key] = draw(_values)
    if draw(st.booleans()):
        doc['channels'] = draw(
            st.lists(
                st.fixed_dictionaries(
                    {
                        'name': st.text(max_size=10) | _scalars,
                        'unit': st.text(max_size=5) | _scalars,
                    }
                ),
                max_size=4,
            )
        )
    return json.dumps(doc, allow_nan=True)


@FUZZ
@given(st.one_of(_mutated_info(), st.text(max_size=200), _values.map(json.dumps)))
def test_any_daq_info_text_gives_a_valid_description_or_a_signal_error(text):
    try:
        info = StreamInfo.from_json(text)
    except SignalError as exc:
        assert str(exc)
        return
    low, high = SAMPLE_RATE_RANGE_HZ
    assert math.isfinite(info.sample_rate_hz) and low <= info.sample_rate_hz <= high
    assert isinstance(info.block_size, int) and info.block_size > 0
    names = info.channel_names
    assert names and len(set(names)) == len(names)
    assert all(n.isidentifier() and '/' not in n for n in names)
    # What a node republishes parses back to the same description.
    assert StreamInfo.from_json(info.to_json()) == info


@st.composite
def _frames_message(draw):
    from sensor_msgs.msg import PointCloud2, PointField

    channels = draw(st.integers(0, 5))
    width = draw(st.integers(0, 64))
    msg = PointCloud2()
    msg.height = draw(st.sampled_from([1, 1, 1, 0, 2]))
    msg.width = width
    msg.is_bigendian = draw(st.sampled_from([False, False, True]))
    msg.fields = [
        PointField(
            name=draw(st.sampled_from(['accel_x', 'tach', 'a', ''])) + str(i),
            offset=draw(st.sampled_from([4 * i, 4 * i, 4 * i + 1, 0])),
            datatype=draw(st.sampled_from([PointField.FLOAT32] * 3 + [PointField.FLOAT64])),
            count=draw(st.sampled_from([1, 1, 1, 2])),
        )
        for i in range(channels)
    ]
    msg.point_step = draw(st.sampled_from([4 * channels, 4 * channels, 8 * channels, 3]))
    size = draw(st.sampled_from([width * msg.point_step, width * msg.point_step, 0, 7]))
    msg.data = draw(st.binary(min_size=size, max_size=size))
    return msg


@FUZZ
@given(_frames_message())
def test_any_daq_frames_message_gives_a_consistent_block_or_a_signal_error(msg):
    from gerotor_ros.ros.frames import frames_array

    try:
        names, block = frames_array(msg)
    except SignalError as exc:
        assert str(exc)
        return
    assert block.shape == (msg.width, len(msg.fields)) and block.dtype == np.float32
    assert names == [f.name for f in msg.fields]


@st.composite
def _block_stream(draw):
    """Blocks of a 2-channel stream: stamps jittered, repeated, stepped; NaN now and then."""
    block = draw(st.sampled_from([64, 256]))
    fs = 25600.0
    period_ns = round(block * 1e9 / fs)
    stamps, t = [], 10**18
    for _ in range(draw(st.integers(1, 40))):
        t += draw(
            st.sampled_from(
                [period_ns] * 8 + [0, -period_ns, 3 * period_ns, 10**9 * 5, -(10**9) * 3]
            )
        )
        stamps.append(max(t, 0))
    nan_at = draw(st.lists(st.integers(0, len(stamps) - 1), max_size=4))
    nan_cols = draw(st.lists(st.sampled_from([(0,), (1,), (0, 1)]), min_size=4, max_size=4))
    return fs, block, stamps, nan_at, nan_cols


@FUZZ
@given(_block_stream())
def test_the_sequencer_never_raises_and_passes_only_finite_ordered_blocks(stream):
    from gerotor_ros.core.stream import ChannelInfo

    fs, block, stamps, nan_at, nan_cols = stream
    info = StreamInfo(
        fs, block, (ChannelInfo('accel_x', 'm/s^2'), ChannelInfo('tach', 'V')), 'sim'
    )
    seq = BlockSequencer()
    events = list(seq.add_info(info))
    for k, stamp in enumerate(stamps):
        data = np.full((block, 2), float(k), dtype=np.float32)
        if k in nan_at:
            data[:5, list(nan_cols[nan_at.index(k) % 4])] = np.nan
        events += seq.add_block(stamp, ['accel_x', 'tach'], data)
    events += seq.finish()
    last_end = {}
    segment = 0
    for event in events:
        assert isinstance(event, (Block, Gap, Rejected, Segment))
        if isinstance(event, Segment):
            segment = event.number
        if isinstance(event, Block):
            assert np.isfinite(event.data).all()
            assert event.index >= last_end.get(segment, 0)
            last_end[segment] = event.index + event.data.shape[0]
        if isinstance(event, Rejected):
            assert event.kind and event.reason
    placed = sum(isinstance(e, Block) for e in events)
    assert placed <= len(stamps)


@pytest.fixture(scope='module')
def intact_bag(tmp_path_factory):
    names, samples = synthetic_stream(1.0, 1500.0)
    path = tmp_path_factory.mktemp('fuzz') / 'bag'
    write_bag(path, names, samples)
    return path


@settings(
    max_examples=25, derandomize=True, deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)  # fmt: skip
@given(
    target=st.sampled_from(['mcap', 'metadata']),
    cut=st.floats(0.0, 1.0),
    flips=st.lists(st.tuples(st.floats(0.0, 1.0), st.integers(1, 255)), max_size=6),
)
def test_a_mutated_bag_is_read_recovered_or_refused_with_a_bag_error(
    intact_bag, tmp_path_factory, target, cut, flips
):
    bag = tmp_path_factory.mktemp('mutated') / 'bag'
    shutil.copytree(intact_bag, bag)
    victim = next(bag.glob('*.mcap')) if target == 'mcap' else bag / 'metadata.yaml'
    data = bytearray(victim.read_bytes())
    for where, xor in flips:
        data[int(where * (len(data) - 1))] ^= xor
    victim.write_bytes(bytes(data[: max(1, int(len(data) * (0.5 + cut / 2)))]))
    try:
        result, contents = replay_bag(bag)
    except BagError as exc:
        assert str(exc)
        return
    assert result.blocks >= 0 and result.duration_s >= 0
