"""The fixed topics of the contract (docs/contract.md) and their message types."""

FRAMES_TOPIC = '/gerotor/daq/frames'
INFO_TOPIC = '/gerotor/daq/info'
ENCODER_TOPIC = '/gerotor/encoder/joint_states'

STANDARD_TOPICS = {
    '/gerotor/daq/frames': 'sensor_msgs/msg/PointCloud2',
    '/gerotor/daq/info': 'std_msgs/msg/String',
    '/gerotor/encoder/joint_states': 'sensor_msgs/msg/JointState',
    '/gerotor/sim/truth': 'sensor_msgs/msg/PointCloud2',
    '/gerotor/alerts': 'diagnostic_msgs/msg/DiagnosticArray',
    '/diagnostics': 'diagnostic_msgs/msg/DiagnosticArray',
}
"""Topics whose type is known before any publisher exists (the recorder subscribes at once)."""

LATCHED_TOPICS = ('/gerotor/daq/info',)
"""Topics published transient-local (the CameraInfo pattern)."""


def channel_topics(channels: list[str]) -> dict[str, str]:
    """Return the per-channel feature topics our nodes publish for DAQ ``channels``, with types.

    The recorder subscribes to them as soon as ``daq/info`` names the channels, before the
    monitors publish their first values.
    """
    topics = {}
    for ch in channels:
        topics[f'/gerotor/monitor/{ch}'] = 'sensor_msgs/msg/JointState'
        topics[f'/gerotor/band_rms/{ch}'] = 'sensor_msgs/msg/JointState'
        for shaft in ('input', 'idle', 'output'):
            topics[f'/gerotor/tsa/{ch}/{shaft}/features'] = 'sensor_msgs/msg/JointState'
    return topics
