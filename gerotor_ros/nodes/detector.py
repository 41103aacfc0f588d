"""``detector`` node: cavitation and backlash-impact alarms with industrial semantics.

Subscribes the frame features of one channel (``monitor/<channel>`` from ``tsa``) and
``daq/frames`` (sensor faults, staleness); publishes level changes on ``alerts`` and every
status on ``/diagnostics`` about once a second. Services ``~/acknowledge`` and
``~/relearn_baseline`` (``std_srvs/srv/Trigger``).
"""

from __future__ import annotations

from typing import Any

from rclpy.time import Time

from gerotor_ros.core.monitoring.alarm_processor import AlarmProcessor, SensorChange
from gerotor_ros.core.monitoring.alarms import Level, Transition, level_name
from gerotor_ros.core.monitoring.config import DETECTOR_SPECS, RULES, RUN_TIME_RULE_KEYS
from gerotor_ros.core.monitoring.sensor_checks import sensor_status_name
from gerotor_ros.core.monitoring.sequencer import Block, Rejected
from gerotor_ros.core.stream import StreamInfo, stamp_to_ns
from gerotor_ros.ros import qos
from gerotor_ros.ros.messages import (
    DiagnosticArray,
    DiagnosticStatus,
    JointState,
    Trigger,
    diagnostic_array,
    feature_values,
)
from gerotor_ros.ros.node import GerotorNode, run_node
from gerotor_ros.ros.stream_input import StreamInput

SPECS = DETECTOR_SPECS


class DetectorNode(GerotorNode):
    """Adapter: features and blocks -> :class:`AlarmProcessor` -> alerts and statuses.

    Data states: *waiting* (no block yet), *live*, *stale* (no block for ``stale_after_s``
    while the source is still on the graph: something broke, statuses go STALE and
    ``alerts`` says so once) and *ended* (the ``daq/frames`` publishers left: a normal end
    of the stream, said once on ``alerts`` as ``gerotor/detector``, not as sensor faults).
    """

    SPECS = DETECTOR_SPECS

    def __init__(self) -> None:
        super().__init__('detector')
        p = self.params
        self.alarms = AlarmProcessor(p)
        self.alerts_pub = self.create_publisher(DiagnosticArray, 'alerts', qos.EVENTS)
        self.create_subscription(
            JointState, f'monitor/{p["channel"]}', self._on_features, qos.STREAM
        )
        self.input = StreamInput(
            self, self._on_segment, self._on_block, lambda gap: None, self._on_rejected
        )
        self.last_frames: Time | None = None
        self.last_features: Time | None = None
        self._state = 'waiting'
        self.create_service(Trigger, '~/acknowledge', self._acknowledge)
        self.create_service(Trigger, '~/relearn_baseline', self._relearn)

    def on_params_changed(self, changed: dict[str, Any]) -> None:
        """Apply changed rule settings at once, keeping each rule's level and clocks."""
        super().on_params_changed(changed)
        for rule in RULES:
            settings = {
                key: self.params[f'{rule}.{key}']
                for key in RUN_TIME_RULE_KEYS
                if f'{rule}.{key}' in changed
            }
            if settings:
                self.alarms.configure_rule(rule, settings)

    def _on_segment(self, info: StreamInfo) -> None:
        self.alarms.set_stream(info)
        for problem in self.alarms.problems:
            self.report_error(problem, 'configuration')

    def _on_block(self, block: Block) -> None:
        self.last_frames = self.get_clock().now()
        self._state = 'live'
        fault_before = self.alarms.channel_fault
        changes = self.alarms.add_block(block.data, block.invalid)
        if changes:
            statuses = [self._sensor_status(c.channel, c) for c in changes]
            if (self.alarms.channel_fault is None) != (fault_before is None):
                # The process alarms depend on that channel: they go STALE with the reason
                # (or come back), said with the sensor's change.
                statuses += [self._rule_status(name) for name in self.alarms.rules]
            self._announce(statuses)

    def _on_rejected(self, rejected: Rejected) -> None:
        # A block dropped for NaN/inf samples is a bad block of those channels' sensors.
        if rejected.channels:
            changes = self.alarms.add_bad_block(rejected.channels, 'NaN/inf samples')
            if changes:
                self._announce([self._sensor_status(c.channel, c) for c in changes])

    def _on_features(self, msg: JointState) -> None:
        self.last_features = self.get_clock().now()
        changes = self.alarms.add_frame(stamp_to_ns(msg.header.stamp), feature_values(msg))
        if changes:
            self._announce([self._rule_status(c.name, c) for c in changes])

    def _update_state(self) -> str:
        """Return the data state, moving live -> stale/ended when blocks stop."""
        if self._state in ('live', 'stale'):
            last = self.last_frames
            limit = self.params['stale_after_s'] * 1e9
            quiet = last is None or (self.get_clock().now() - last).nanoseconds > limit
            if quiet:
                source_gone = self.count_publishers(self.input.frames_topic) == 0
                self._state = 'ended' if source_gone else 'stale'
        return self._state

    def _rule_status(self, name: str, change: Transition | None = None) -> DiagnosticStatus:
        rule = self.alarms.rule(name)
        values: dict[str, Any] = dict(rule.status_values())
        state = self._state
        if change is None and state != 'live':
            message = {'waiting': 'no data yet', 'stale': 'no data', 'ended': 'end of stream'}
            return self.status(rule.config.name, 'STALE', message[state], values)
        fault = self.alarms.channel_fault
        if fault is not None and change is None:
            return self.status(rule.config.name, 'STALE', fault, values)
        values['speed_rpm'] = self.alarms.speed_rpm
        if change is not None:
            values['data_time_s'] = f'{change.time_s:.6f}'  # stamp time of the change
        message_text = change.message if change is not None else rule.message()
        return self.status(rule.config.name, rule.level.name, message_text, values)

    def _sensor_status(self, name: str, change: SensorChange | None = None) -> DiagnosticStatus:
        check = self.alarms.sensors[name]
        state = self._state
        if change is None and state != 'live':
            message = {'waiting': 'no frames yet', 'stale': 'no frames', 'ended': 'end of stream'}
            return self.status(sensor_status_name(name), 'STALE', message[state], {})
        level = self.alarms.sensor_level[name]
        message_text = check.reason if level != Level.OK else 'ok'
        return self.status(
            sensor_status_name(name), level.name, message_text, {'bad_blocks': check.bad_blocks}
        )

    def _announce(self, statuses: list[DiagnosticStatus]) -> None:
        self.alerts_pub.publish(diagnostic_array(statuses, self._now_ns()))
        self.publish_statuses(statuses)
        for s in statuses:
            self.get_logger().info(f'{s.name}: {level_name(s.level)} - {s.message}')

    def _now_ns(self) -> int:
        return int(self.get_clock().now().nanoseconds)

    def extra_statuses(self) -> list[DiagnosticStatus]:
        before = self._state
        state = self._update_state()
        statuses = [self._rule_status(name) for name in self.alarms.rules]
        statuses += [self._sensor_status(name) for name in self.alarms.sensors]
        if state != before and state == 'stale':
            # Data stopped while the source is still there: that is a fault, said once.
            self.alerts_pub.publish(diagnostic_array(statuses, self._now_ns()))
        elif state != before and state == 'ended':
            # The source left: the stream ended normally, said once and not as a fault.
            level, message, values = self.node_status()
            status = self.status('gerotor/detector', level, message, values)
            self.alerts_pub.publish(diagnostic_array([status], self._now_ns()))
            self.get_logger().info('end of stream: the daq/frames publishers left')
        return statuses

    def node_status(self) -> tuple[str, str, dict[str, Any]]:
        level, message, values = super().node_status()
        state = self._state
        values['blocks'] = self.input.blocks
        if state == 'waiting':
            if self.input.info is None:
                return 'STALE', self.input.waiting_message, values
            return 'STALE', 'waiting for daq/frames', values
        if state == 'stale':
            return 'STALE', 'no daq/frames', values
        if state == 'ended':
            return level, 'end of stream', values
        return level, message, values

    def _acknowledge(
        self, request: Trigger.Request, response: Trigger.Response
    ) -> Trigger.Response:
        changes = self.alarms.acknowledge()
        if changes:
            self._announce([self._rule_status(c.name, c) for c in changes])
        response.success = True
        response.message = f'acknowledged; {len(changes)} alarm(s) reset'
        return response

    def _relearn(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        learning = self.alarms.relearn()
        response.success = bool(learning)
        response.message = (
            f'relearning baseline of {", ".join(learning)}'
            if learning
            else 'no rule has baseline learning (baseline_s = 0)'
        )
        return response


def main(args: list[str] | None = None) -> int:
    """Run the detector node (console script)."""
    return run_node(DetectorNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
