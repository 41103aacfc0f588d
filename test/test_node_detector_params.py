"""The detector's thresholds, delays and enable flags change at run time, from another
process, through the standard rcl_interfaces SetParameters service."""

from __future__ import annotations

import itertools

from conftest import RosClient

FRAME_S = 0.16
T0_NS = 1_700_000_000 * 10**9


def _set(client: RosClient, **values):
    """Call /gerotor/detector/set_parameters with ``values`` (in order); return the results."""
    from rcl_interfaces.srv import SetParameters
    from rclpy.parameter import Parameter

    service = client.node.create_client(SetParameters, '/gerotor/detector/set_parameters')
    assert service.wait_for_service(timeout_sec=15)
    request = SetParameters.Request()
    request.parameters = [
        Parameter(name.replace('__', '.'), value=value).to_parameter_msg()
        for name, value in values.items()
    ]
    future = service.call_async(request)
    assert client.spin_until(future.done, timeout=15)
    client.node.destroy_client(service)
    return future.result().results


class FeatureSource:
    """Publishes tsa-like frames of monitor/accel_x with a given cavitation index."""

    def __init__(self, client: RosClient) -> None:
        from sensor_msgs.msg import JointState

        from gerotor_ros.ros import qos

        self.client = client
        self.pub = client.node.create_publisher(JointState, '/gerotor/monitor/accel_x', qos.STREAM)
        self.count = itertools.count()

    def publish(self, index: float, frames: int) -> None:
        from sensor_msgs.msg import JointState

        for _ in range(frames):
            k = next(self.count)
            stamp = T0_NS + round(k * FRAME_S * 1e9)
            msg = JointState(name=['speed_rpm', 'hf_cavitation_index', 'hf_impact_index'],
                             position=[1500.0, index, 0.0])  # fmt: skip
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp, 10**9)
            self.pub.publish(msg)
            self.client.spin_for(0.02)


def test_thresholds_delays_and_enable_flags_are_set_at_run_time_and_checked(launch, ros_client):
    from diagnostic_msgs.msg import DiagnosticArray

    from gerotor_ros.ros import qos

    levels: list[tuple[int, str]] = []

    def on_alerts(msg: DiagnosticArray) -> None:
        levels.extend(
            (int.from_bytes(s.level, 'little') if isinstance(s.level, bytes) else int(s.level),
             s.message)
            for s in msg.status if s.name == 'gerotor/cavitation'
        )  # fmt: skip

    ros_client.node.create_subscription(DiagnosticArray, '/gerotor/alerts', on_alerts, qos.EVENTS)
    node = launch('detector')
    source = FeatureSource(ros_client)
    assert ros_client.spin_until(lambda: source.pub.get_subscription_count() > 0), node.stderr

    # 0.15 is above the default alert level (0.06): WARN after the 0.6 s enter delay.
    source.publish(0.15, 8)
    assert ros_client.spin_until(lambda: levels and levels[-1][0] == 1), node.stderr

    # Raised thresholds (danger first: alert < danger must hold after every change), a
    # shorter leave delay: the same value is OK again 0.5 s of data later.
    results = _set(ros_client, cavitation__danger=0.5, cavitation__alert=0.3,
                   cavitation__leave_delay_s=0.5)  # fmt: skip
    assert [r.successful for r in results] == [True, True, True], [r.reason for r in results]
    source.publish(0.15, 6)
    assert ros_client.spin_until(lambda: levels[-1][0] == 0), (levels, node.stderr)
    assert 'parameter cavitation.alert: 0.06 -> 0.3' in node.stderr

    # Refused: an alert level above danger, a value out of range, a read-only parameter.
    refused = _set(ros_client, cavitation__alert=0.9)
    assert not refused[0].successful and 'alert' in refused[0].reason
    refused = _set(ros_client, cavitation__hysteresis=1.5)
    assert not refused[0].successful
    refused = _set(ros_client, channel='accel_y')
    assert not refused[0].successful

    # The new levels judge: 0.4 is above the new alert level; disabled, the rule stays OK.
    source.publish(0.4, 8)
    assert ros_client.spin_until(lambda: levels[-1][0] == 1), (levels, node.stderr)
    assert _set(ros_client, cavitation__enabled=False)[0].successful
    source.publish(0.4, 6)
    assert ros_client.spin_until(lambda: levels[-1][0] == 0), (levels, node.stderr)
    assert 'disabled' in levels[-1][1]
    node.assert_alive()
