"""The fixed topics of the contract (../shared/DESIGN.md) and their message types."""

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
