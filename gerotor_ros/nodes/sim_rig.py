"""``sim_rig`` node: a simulated pump on a rig, publishing DAQ frames like a real one.

Publishes ``daq/frames`` (PointCloud2), the latched ``daq/info``, ``encoder/joint_states``
and ground truth on ``sim/truth``, paced to real time times ``rate_factor``.
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np

# Humble defines ClockType in rclpy.clock; later releases re-export it there.
from rclpy.clock import Clock, ClockType  # type: ignore[attr-defined]

from gerotor_ros.core.errors import GerotorError, ParameterError
from gerotor_ros.core.rig.config import SIM_RIG_SPECS
from gerotor_ros.core.rig.simulated import build_rig
from gerotor_ros.ros import qos
from gerotor_ros.ros.errors import NodeFinishedError
from gerotor_ros.ros.frames import frames_message, info_message
from gerotor_ros.ros.messages import JointState, PointCloud2, String, joint_readings
from gerotor_ros.ros.node import GerotorNode, run_node

TRUTH_CHANNELS = ['dte12_m', 'dte23_m', 'contact12', 'contact23', 'a12_m_s2', 'omega1_rad_s']

SHAFTS = ('input_shaft', 'idle_shaft', 'output_shaft')
"""Joint names of the ``encoder/joint_states`` readings (angles in rad, speeds in rad/s)."""

SHAFT_ANGLES = ('encoder_rad', 'theta2_rad', 'theta3_rad')
"""The rig's truth keys of the angles of :data:`SHAFTS` (rad)."""

SPECS = SIM_RIG_SPECS


SOURCE_PATIENCE_S = 30.0
"""How long the simulator waits for a subscriber that does not keep up before it drops."""


class SimRigNode(GerotorNode):
    """Adapter: :class:`SimulatedRig` blocks -> daq/frames, encoder and truth messages."""

    SPECS = SPECS

    def __init__(self) -> None:
        super().__init__('sim_rig')
        try:
            self.rig = build_rig(self.params)
        except GerotorError as exc:
            raise ParameterError(str(exc)) from None
        fs = self.rig.sensors.sample_rate_hz
        self.fs = fs
        self.block_s = self.rig.block_size / fs
        self.info = self.rig.stream_info()
        self.frames_pub = self.create_publisher(PointCloud2, 'daq/frames', qos.FRAMES)
        self.info_pub = self.create_publisher(String, 'daq/info', qos.LATCHED)
        self.encoder_pub = self.create_publisher(JointState, 'encoder/joint_states', qos.STREAM)
        self.truth_pub = self.create_publisher(PointCloud2, 'sim/truth', qos.STREAM)
        self.info_pub.publish(info_message(self.info))
        self.encoder_step = max(1, round(fs / self.params['encoder_rate_hz']))
        self.t0_ns: int | None = None
        self.max_blocks = (
            math.ceil(self.params['duration_s'] / self.block_s) if self.params['duration_s'] else 0
        )
        # Pacing is wall-clock business (how fast to produce), so it runs on the steady clock;
        # every stamp comes from the node clock at start plus the sample index.
        self._start: float | None = None
        self._wait_since: float | None = None
        period = max(self.block_s / self.params['rate_factor'] / 4, 1e-3)
        self._timer = self.create_timer(
            period, self._tick, clock=Clock(clock_type=ClockType.STEADY_TIME)
        )
        self.get_logger().info(
            f'simulating {self.rig.profile.start_rpm:g} rpm'
            + (f' -> {self.rig.profile.end_rpm:g} rpm' if self.rig.profile.end_rpm else '')
            + f', {fs:g} Hz x {len(self.rig.chain.channels)} channels, blocks of {self.rig.block_size}'
        )

    def _ready(self, now: float) -> bool:
        # A volatile message published before a subscriber has matched is lost to it: the
        # recorder and the monitors can ask the simulation to wait for them.
        want = self.params['wait_for_subscribers']
        if not want or self._start is not None:
            return True
        if self._wait_since is None:
            self._wait_since = now
        if self.frames_pub.get_subscription_count() >= want:
            return True
        if now - self._wait_since > 30.0:
            self.get_logger().warning(
                f'only {self.frames_pub.get_subscription_count()} of {want} subscribers after 30 s; starting'
            )
            return True
        return False

    def _tick(self) -> None:
        now = time.monotonic()
        if not self._ready(now):
            return
        if self._start is None:
            self._start = now
            self.t0_ns = self.get_clock().now().nanoseconds
        due = int((now - self._start) * self.params['rate_factor'] / self.block_s) + 1
        for _ in range(8):  # bounded catch-up keeps the executor responsive
            if self.max_blocks and self.rig.blocks >= self.max_blocks:
                raise NodeFinishedError(f'simulated {self.params["duration_s"]:g} s; stopping')
            if self.rig.blocks >= due:
                break
            self._publish_block()

    def _publish_block(self) -> None:
        assert self.t0_ns is not None
        index = self.rig.next_index
        block = self.rig.next_block()
        stamp_ns = self.t0_ns + round(index * 1e9 / self.fs)
        frame_id = self.params['frame_id']
        # A simulator can wait: with a slow reliable subscriber (a recorder at 10x) it slows
        # down instead of losing blocks.
        self.publish_paced(
            self.frames_pub,
            frames_message(block.samples, self.rig.chain.channels, stamp_ns, frame_id),
            f'block at {stamp_ns} ns',
            SOURCE_PATIENCE_S,
        )
        if self.params['publish_truth']:
            truth = np.column_stack([block.truth[k] for k in TRUTH_CHANNELS])
            self.publish_paced(
                self.truth_pub,
                frames_message(truth, TRUTH_CHANNELS, stamp_ns, frame_id),
                f'truth at {stamp_ns} ns',
                SOURCE_PATIENCE_S,
            )
        p = self.rig.model
        ratios = (1.0, p.teeth_input / p.teeth_idler, p.teeth_input / p.teeth_output)
        for k in range(-index % self.encoder_step, block.samples.shape[0], self.encoder_step):
            omega = float(block.truth['omega1_rad_s'][k])
            msg = joint_readings(
                SHAFTS,
                [float(block.truth[key][k]) for key in SHAFT_ANGLES],
                [omega * r for r in ratios],
                self.t0_ns + round((index + k) * 1e9 / self.fs),
                frame_id,
            )
            self.publish_paced(self.encoder_pub, msg, 'encoder reading', SOURCE_PATIENCE_S)

    def node_status(self) -> tuple[str, str, dict[str, Any]]:
        level, message, values = super().node_status()
        t = self.rig.next_index / self.fs
        values.update(
            simulated_s=t,
            blocks=self.rig.blocks,
            publish_waits=self.publish_waits,
            input_speed_rpm=float(self.rig.profile.speed_rpm(t)),
        )
        return level, message, values


def main(args: list[str] | None = None) -> int:
    """Run the sim_rig node (console script)."""
    return run_node(SimRigNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
