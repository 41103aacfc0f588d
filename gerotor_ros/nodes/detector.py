"""``detector`` node: cavitation and backlash-impact alarms with industrial semantics.

Subscribes the frame features of one channel (``monitor/<channel>`` from ``tsa``) and
``daq/frames`` (sensor faults, staleness); publishes level changes on ``alerts`` and every
status on ``/diagnostics`` about once a second. Services ``~/acknowledge`` and
``~/relearn_baseline`` (``std_srvs/srv/Trigger``).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from numpy.typing import NDArray
from rclpy.time import Time
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from gerotor_ros.core.detect import (
    AlarmRule,
    Level,
    SensorCheck,
    Transition,
    block_sensor_stats,
)
from gerotor_ros.core.stream import StreamInfo
from gerotor_ros.ros import qos
from gerotor_ros.ros.frames import stamp_to_ns
from gerotor_ros.ros.node import GerotorNode, run_node
from gerotor_ros.ros.stream_input import StreamInput
from gerotor_ros.specs import DETECTOR_SPECS, RULES, rule_config

SPECS = DETECTOR_SPECS


class DetectorNode(GerotorNode):
    """Adapter: features -> :class:`AlarmRule` per rule; frames -> :class:`SensorCheck`."""

    SPECS = DETECTOR_SPECS

    def __init__(self) -> None:
        super().__init__('detector')
        p = self.params
        self.rules = {r: AlarmRule(rule_config(r, p)) for r in RULES}
        self.sensors: dict[str, SensorCheck] = {}
        self.sensor_level: dict[str, Level] = {}
        self.alerts_pub = self.create_publisher(DiagnosticArray, 'alerts', qos.EVENTS)
        self.create_subscription(
            JointState, f'monitor/{p["channel"]}', self._on_features, qos.STREAM
        )
        self.input = StreamInput(self, self._on_info, self._on_block, lambda n: None)
        self.last_frames: Time | None = None
        self.last_features: Time | None = None
        self.speed = math.nan
        self._was_stale = False  # alerts carries the change to STALE once
        self.create_service(Trigger, '~/acknowledge', self._acknowledge)
        self.create_service(Trigger, '~/relearn_baseline', self._relearn)

    def _on_info(self, info: StreamInfo) -> None:
        p = self.params
        self.sensors = {
            c.name: SensorCheck(
                c.name, p['flat_threshold'], p['clip_level'], blocks_to_fault=p['fault_blocks']
            )
            for c in info.channels
            if c.name != 'tach'
        }
        self.sensor_level = {n: Level.OK for n in self.sensors}
        self.columns = {c.name: i for i, c in enumerate(info.channels)}

    def _on_block(self, index: int, block: NDArray[np.float32]) -> None:
        self.last_frames = self.get_clock().now()
        # All channels in two array operations (the clip level is one parameter for all).
        ptp, clipped = block_sensor_stats(block, self.params['clip_level'])
        for name, check in self.sensors.items():
            column = self.columns[name]
            level = check.update_stats(float(ptp[column]), float(clipped[column]))
            if level != self.sensor_level[name]:
                self.sensor_level[name] = level
                self._announce([self._sensor_status(name)])

    def _on_features(self, msg: JointState) -> None:
        self.last_features = self.get_clock().now()
        values = dict(zip(msg.name, msg.position))
        t = stamp_to_ns(msg.header.stamp) * 1e-9
        self.speed = values.get('speed_rpm', math.nan)
        changes = []
        for rule in self.rules.values():
            value = values.get(rule.config.indicator)
            if value is None:
                continue
            change = rule.update(t, float(value), self.speed)
            if change is not None:
                changes.append(change)
        if changes:
            self._announce(
                [self._rule_status(self.rules[c.name.split('/', 1)[1]], c) for c in changes]
            )

    def _stale(self) -> bool:
        now = self.get_clock().now()
        limit = self.params['stale_after_s'] * 1e9
        last = self.last_frames
        return last is None or (now - last).nanoseconds > limit

    def _rule_status(self, rule: AlarmRule, change: Transition | None = None) -> DiagnosticStatus:
        if self._stale():
            return self.status(rule.config.name, 'STALE', 'no data', rule.status_values())
        level = rule.level.name
        message = change.message if change is not None else rule.message()
        values: dict[str, Any] = dict(rule.status_values())
        values['speed_rpm'] = self.speed
        if change is not None:
            values['data_time_s'] = f'{change.time_s:.6f}'  # stamp time of the change
        return self.status(rule.config.name, level, message, values)

    def _sensor_status(self, name: str) -> DiagnosticStatus:
        check = self.sensors[name]
        if self._stale():
            return self.status(f'gerotor/sensor/{name}', 'STALE', 'no frames', {})
        level = self.sensor_level[name]
        message = check.reason if level != Level.OK else 'ok'
        return self.status(
            f'gerotor/sensor/{name}', level.name, message, {'bad_blocks': check.bad_blocks}
        )

    def _announce(self, statuses: list[DiagnosticStatus]) -> None:
        array = DiagnosticArray()
        array.header.stamp = self.get_clock().now().to_msg()
        array.status = statuses
        self.alerts_pub.publish(array)
        self.publish_statuses(statuses)
        for s in statuses:
            self.get_logger().info(f'{s.name}: level {s.level} - {s.message}')

    def extra_statuses(self) -> list[DiagnosticStatus]:
        stale = self._stale()
        statuses = [self._rule_status(rule) for rule in self.rules.values()]
        statuses += [self._sensor_status(name) for name in self.sensors]
        if stale and not self._was_stale:
            self.alerts_pub.publish(DiagnosticArray(status=statuses))
        self._was_stale = stale
        return statuses

    def node_status(self) -> tuple[str, str, dict[str, Any]]:
        level, message, values = super().node_status()
        if self._stale():
            return 'STALE', 'no daq/frames', values
        return level, message, values

    def _acknowledge(
        self, request: Trigger.Request, response: Trigger.Response
    ) -> Trigger.Response:
        changes = [
            c for c in (rule.acknowledge() for rule in self.rules.values()) if c is not None
        ]
        if changes:
            self._announce(
                [self._rule_status(self.rules[c.name.split('/', 1)[1]], c) for c in changes]
            )
        response.success = True
        response.message = f'acknowledged; {len(changes)} alarm(s) reset'
        return response

    def _relearn(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        learning = [r.config.name for r in self.rules.values() if r.config.baseline_s > 0]
        for rule in self.rules.values():
            rule.relearn()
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
