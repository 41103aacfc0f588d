"""``daq/frames`` (PointCloud2) and ``daq/info`` (String JSON) conversions.

One PointCloud2 = one block of simultaneously sampled frames: ``height = 1``, ``width = N``,
one FLOAT32 field per channel, interleaved little-endian (see docs/contract.md).
"""

from __future__ import annotations

import numpy as np
from builtin_interfaces.msg import Time
from numpy.typing import NDArray
from sensor_msgs.msg import PointCloud2, PointField
from std_msgs.msg import String

from gerotor_ros.core.errors import SignalError
from gerotor_ros.core.stream import StreamInfo


def ns_to_stamp(ns: int) -> Time:
    """Return integer nanoseconds as ``builtin_interfaces/Time``."""
    sec, nanosec = divmod(int(ns), 1_000_000_000)
    return Time(sec=sec, nanosec=nanosec)


def frames_message(
    samples: NDArray[np.floating], names: list[str], stamp_ns: int, frame_id: str
) -> PointCloud2:
    """Build a ``daq/frames`` message from a block of shape (n, channels)."""
    block = np.ascontiguousarray(samples, dtype='<f4')
    n, channels = block.shape
    if channels != len(names):
        raise SignalError(f'{channels} columns but {len(names)} channel names')
    msg = PointCloud2()
    msg.header.stamp = ns_to_stamp(stamp_ns)
    msg.header.frame_id = frame_id
    msg.height = 1
    msg.width = n
    msg.fields = [
        PointField(name=name, offset=4 * i, datatype=PointField.FLOAT32, count=1)
        for i, name in enumerate(names)
    ]
    msg.is_bigendian = False
    msg.point_step = 4 * channels
    msg.row_step = msg.point_step * n
    # bytes assignment is a memcpy; assigning an ndarray view is ~1000x slower in rclpy.
    msg.data = block.tobytes()
    msg.is_dense = True
    return msg


def frames_array(msg: PointCloud2) -> tuple[list[str], NDArray[np.float32]]:
    """Return the channel names and a zero-copy (n, channels) float32 view of a block.

    Raises
    ------
    SignalError
        If the message is not laid out as the ``daq/frames`` contract says.
    """
    names = [f.name for f in msg.fields]
    channels = len(names)
    if channels == 0:
        raise SignalError('daq/frames message has no fields')
    for i, field in enumerate(msg.fields):
        if field.datatype != PointField.FLOAT32 or field.offset != 4 * i or field.count != 1:
            raise SignalError(
                f'daq/frames field {field.name!r} is not FLOAT32 at offset {4 * i} '
                '(interleaved float32 expected)'
            )
    if msg.is_bigendian or msg.point_step != 4 * channels or msg.height != 1:
        raise SignalError('daq/frames must be little-endian, height 1, point_step 4*channels')
    expected = msg.width * msg.point_step
    if len(msg.data) != expected:
        raise SignalError(f'daq/frames data has {len(msg.data)} bytes, expected {expected}')
    data = np.frombuffer(msg.data, '<f4')  # array('B') or bytes: no copy either way
    return names, data.reshape(msg.width, channels)


def info_message(info: StreamInfo) -> String:
    """Build the latched ``daq/info`` message."""
    return String(data=info.to_json())
