"""The project's ROS messages: one builder per message shape, and the types the nodes use.

The nodes import message and service types from here (and from :mod:`gerotor_ros.ros.frames`
for ``daq/frames`` and ``daq/info``), never from the message packages: this package is the
only place that knows them. Stamps are integer nanoseconds of the node clock (the data time
of the stream for data messages).

Shapes:

- feature vector: a ``sensor_msgs/JointState`` whose ``name`` are value names (units in the
  names) and ``position`` their values (``band_rms/<channel>``, ``monitor/<channel>``,
  ``tsa/<channel>/<shaft>/features``), ``frame_id`` the channel;
- joint readings: a ``sensor_msgs/JointState`` of shaft angles (rad) and speeds (rad/s)
  (``encoder/joint_states``);
- statuses: ``diagnostic_msgs/DiagnosticStatus`` with ``KeyValue`` values, sent in a
  ``DiagnosticArray`` (``/diagnostics``, ``alerts``);
- ``/clock``: ``rosgraph_msgs/Clock``.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState, PointCloud2
from std_msgs.msg import String
from std_srvs.srv import Trigger

from gerotor_ros.core.monitoring.alarms import Level, level_name
from gerotor_ros.ros.frames import ns_to_stamp

__all__ = [
    'LEVELS',
    'Clock',
    'DiagnosticArray',
    'DiagnosticStatus',
    'JointState',
    'KeyValue',
    'PointCloud2',
    'String',
    'Trigger',
    'clock_message',
    'diagnostic_array',
    'diagnostic_status',
    'feature_values',
    'feature_vector',
    'joint_readings',
    'key_values',
    'level_name',
    'message_class',
]

LEVELS = {
    Level.OK.name: DiagnosticStatus.OK,
    Level.WARN.name: DiagnosticStatus.WARN,
    Level.ERROR.name: DiagnosticStatus.ERROR,
    Level.STALE.name: DiagnosticStatus.STALE,
}
"""``DiagnosticStatus.level`` (bytes) of each level name; :func:`level_name` reads it back."""


def feature_vector(
    names: Sequence[str], values: Iterable[float], stamp_ns: int, frame_id: str
) -> JointState:
    """Return a stamped feature vector: named values in a JointState.

    Parameters
    ----------
    names : sequence of str
        Value names, units in the names (``rms1_m_s2``); the JointState ``name``.
    values : iterable of float
        The values, in the order of ``names`` (their units); the JointState ``position``.
    stamp_ns : int
        Stamp (ns): the data time of the frame the values describe.
    frame_id : str
        The channel the values are of.
    """
    msg = JointState()
    msg.header.stamp = ns_to_stamp(stamp_ns)
    msg.header.frame_id = frame_id
    msg.name = list(names)
    msg.position = [float(v) for v in values]
    return msg


def feature_values(msg: JointState) -> dict[str, float]:
    """Return the named values of a feature vector (units as in the names)."""
    return dict(zip(msg.name, msg.position))


def joint_readings(
    names: Sequence[str],
    positions: Sequence[float],
    velocities: Sequence[float],
    stamp_ns: int,
    frame_id: str = '',
) -> JointState:
    """Return shaft readings in a JointState (``encoder/joint_states``).

    Parameters
    ----------
    names : sequence of str
        Shaft names (``input_shaft``, ``idle_shaft``, ``output_shaft``).
    positions : sequence of float
        Shaft angles (rad, cumulative), in the order of ``names``.
    velocities : sequence of float
        Shaft speeds (rad/s; NaN where unknown), in the order of ``names``.
    stamp_ns : int
        Stamp of the reading (ns).
    frame_id : str
        Frame of the reading (empty when the source has none).
    """
    msg = JointState()
    msg.header.stamp = ns_to_stamp(stamp_ns)
    msg.header.frame_id = frame_id
    msg.name = list(names)
    msg.position = list(positions)
    msg.velocity = list(velocities)
    return msg


def key_values(values: Mapping[str, Any]) -> list[KeyValue]:
    """Return ``values`` as KeyValue pairs (floats with 6 significant digits)."""
    out = []
    for key, value in values.items():
        text = f'{value:.6g}' if isinstance(value, float) else str(value)
        out.append(KeyValue(key=key, value=text))
    return out


def diagnostic_status(
    name: str, level: str, message: str, hardware_id: str, values: Mapping[str, Any]
) -> DiagnosticStatus:
    """Return one DiagnosticStatus.

    Parameters
    ----------
    name : str
        Status name (``gerotor/cavitation``, ``gerotor/sensor/accel_x``, ``gerotor/tsa``).
    level : str
        ``OK``, ``WARN``, ``ERROR`` or ``STALE``.
    message : str
        One line for people.
    hardware_id : str
        Who reports it (the node's fully qualified name).
    values : mapping
        Further values, sent as text (:func:`key_values`).
    """
    return DiagnosticStatus(
        level=LEVELS[level],
        name=name,
        message=message,
        hardware_id=hardware_id,
        values=key_values(values),
    )


def diagnostic_array(statuses: Iterable[DiagnosticStatus], stamp_ns: int) -> DiagnosticArray:
    """Return ``statuses`` in one DiagnosticArray stamped ``stamp_ns`` (ns, node clock)."""
    array = DiagnosticArray()
    array.header.stamp = ns_to_stamp(stamp_ns)
    array.status = list(statuses)
    return array


def clock_message(stamp_ns: int) -> Clock:
    """Return a ``/clock`` message at ``stamp_ns`` (ns)."""
    return Clock(clock=ns_to_stamp(stamp_ns))


def message_class(msgtype: str) -> Any:
    """Return the Python class of a message type name (``sensor_msgs/msg/JointState``).

    Raises
    ------
    ImportError, AttributeError
        If no installed message package defines the type.
    """
    module, _, name = msgtype.replace('/msg/', '.msg.').rpartition('.')
    return getattr(__import__(module, fromlist=[name]), name)
