r"""``encoder`` node: input-shaft angle on ``encoder/joint_states``.

Sources (``source`` parameter):

- ``tach``: derived from the tach channel of ``daq/frames`` (Schmitt trigger, sub-sample edge
  times): one reading per pulse, angle 2 pi k / ``pulses_per_rev``;
- ``serial``: a counter on a serial line (pyserial) sending ``<time_us>,<count>\\n`` lines
  (time in microseconds of the device's clock, cumulative count; ``counts_per_rev`` counts
  per revolution);
- ``nidaqmx``: an NI counter input in angular-encoder mode, x4 decoding, sampled by
  ``sample_clock`` at ``rate_hz`` (needs the NI-DAQmx driver).
"""

from __future__ import annotations

import math
import threading
from typing import Any

import numpy as np

from gerotor_ros.core.errors import ParameterError, SignalError
from gerotor_ros.core.monitoring.sequencer import Block, Gap
from gerotor_ros.core.signal.order import TachDetector, pulse_angles
from gerotor_ros.core.stream import StreamInfo
from gerotor_ros.ros import qos
from gerotor_ros.ros.messages import JointState, joint_readings
from gerotor_ros.ros.node import GerotorNode, run_node
from gerotor_ros.ros.stream_input import StreamInput
from gerotor_ros.sources import nidaqmx_encoder_plan
from gerotor_ros.specs.sources import ENCODER_SPECS

SPECS = ENCODER_SPECS


class EncoderNode(GerotorNode):
    """Adapter: tach edges / serial counts -> JointState readings of ``input_shaft``."""

    SPECS = SPECS

    def __init__(self) -> None:
        super().__init__('encoder')
        p = self.params
        self.pub = self.create_publisher(JointState, 'encoder/joint_states', qos.STREAM)
        self.readings = 0
        self._last: tuple[int, float] | None = None
        if p['source'] == 'tach':
            self.detector: TachDetector | None = None
            self.input = StreamInput(self, self._on_info, self._on_block, self._on_gap)
        elif p['source'] == 'serial':
            self._open_serial(p)
        else:
            self._open_nidaqmx(p)

    # -- tach -----------------------------------------------------------------------------
    def _on_info(self, info: StreamInfo) -> None:
        p = self.params
        if p['tach_channel'] not in info.channel_names:
            self.report_error(
                f'no tach channel {p["tach_channel"]!r} in daq/info {info.channel_names}',
                'no tach',
            )
            self.detector = None
            return
        self.column = info.channel_names.index(p['tach_channel'])
        self.detector = TachDetector(info.sample_rate_hz, p['tach_low_v'], p['tach_high_v'])
        self.pulses = 0
        self._origin_index: int | None = None  # stream index of the detector's first sample

    def _on_gap(self, gap: Gap) -> None:
        # Pulses may have been lost in the gap: the count (angle) cannot continue.
        self.get_logger().info('gap in daq/frames: the angle restarts')
        if self.input.info is not None:
            self._on_info(self.input.info)
        self._last = None

    def _on_block(self, block: Block) -> None:
        if self.detector is None:
            return
        if self._origin_index is None:
            self._origin_index = block.index
        try:
            # Edge times count from the detector's first sample.
            edges = self.detector.update(block.data[:, self.column])
        except SignalError as exc:
            self.report_error(f'tach block dropped: {exc}')
            return
        start_ns = self.input.index_to_ns(self._origin_index)
        angles = pulse_angles(edges.size, self.pulses, self.params['pulses_per_rev'])
        self.pulses += edges.size
        for t, theta in zip(edges, angles):
            self._publish(start_ns + round(t * 1e9), float(theta))

    # -- serial ---------------------------------------------------------------------------
    def _open_serial(self, p: dict[str, Any]) -> None:
        try:
            import serial
        except ImportError:
            raise ParameterError(
                'the serial source needs pyserial: pip install pyserial'
            ) from None
        try:
            self.port = serial.Serial(p['serial_port'], p['serial_baud'], timeout=0.5)
        except (serial.SerialException, OSError) as exc:
            raise ParameterError(f'cannot open serial port {p["serial_port"]}: {exc}') from None
        self._stop = threading.Event()
        self._origin: tuple[int, int] | None = None
        threading.Thread(target=self._read_serial, daemon=True).start()

    def _read_serial(self) -> None:
        per_rev = self.params['counts_per_rev']
        while not self._stop.is_set():
            try:
                line = self.port.readline().decode('ascii', errors='replace').strip()
            except Exception as exc:  # the device went away: report, retry
                self.report_error(f'serial read failed: {exc}', 'serial error')
                self._stop.wait(1.0)
                continue
            if not line:
                continue
            try:
                t_us, count = (int(v) for v in line.split(','))
            except ValueError:
                self.report_error(f'serial line {line!r} is not <time_us>,<count>', 'bad line')
                continue
            if self._origin is None:
                # Device time 0 is mapped onto the node clock at the first reading.
                self._origin = (t_us, self.get_clock().now().nanoseconds)
            stamp = self._origin[1] + (t_us - self._origin[0]) * 1000
            self._publish(stamp, 2 * math.pi * count / per_rev)

    # -- nidaqmx --------------------------------------------------------------------------
    def _open_nidaqmx(self, p: dict[str, Any]) -> None:
        try:
            import nidaqmx
            from nidaqmx.errors import DaqError, DaqNotFoundError
        except ImportError:
            raise ParameterError(
                'the nidaqmx source needs the nidaqmx package: pip install nidaqmx'
            ) from None
        try:
            self.task = nidaqmx.Task()
        except DaqNotFoundError:
            raise ParameterError(
                'NI-DAQmx driver not found: install it from ni.com (Linux: python -m nidaqmx installdriver)'
            ) from None
        plan = nidaqmx_encoder_plan(
            p['counter'], p['encoder_lines'], p['rate_hz'], p['sample_clock']
        )
        try:
            self.task.ci_channels.add_ci_ang_encoder_chan(**plan['channel'])
            self.task.timing.cfg_samp_clk_timing(**plan['timing'])
            self.task.start()
        except DaqError as exc:
            self.task.close()
            raise ParameterError(f'NI counter {p["counter"]} could not start: {exc}') from None
        self._stop = threading.Event()
        threading.Thread(target=self._read_counter, daemon=True).start()

    def _read_counter(self) -> None:
        rate = self.params['rate_hz']
        t0 = self.get_clock().now().nanoseconds
        k = 0
        while not self._stop.is_set():
            try:
                angles = self.task.read(
                    number_of_samples_per_channel=max(int(rate / 20), 1), timeout=5.0
                )
            except Exception as exc:  # a counter that stops is reported, the node stays up
                self.report_error(f'counter read failed: {exc}', 'counter error')
                self._stop.wait(1.0)
                continue
            for theta in np.atleast_1d(angles):
                # Hardware-timed: reading k is at k / rate after the start.
                self._publish(t0 + round(k * 1e9 / rate), float(theta))
                k += 1

    # -- common ---------------------------------------------------------------------------
    def _publish(self, stamp_ns: int, theta: float) -> None:
        velocity = float('nan')
        if self._last is not None and stamp_ns > self._last[0]:
            velocity = (theta - self._last[1]) / ((stamp_ns - self._last[0]) * 1e-9)
        self._last = (stamp_ns, theta)
        self.pub.publish(joint_readings(['input_shaft'], [theta], [velocity], stamp_ns))
        self.readings += 1

    def node_status(self) -> tuple[str, str, dict[str, Any]]:
        level, message, values = super().node_status()
        values['readings'] = self.readings
        if self._last is not None:
            values['angle_rad'] = self._last[1]
        return level, message, values


def main(args: list[str] | None = None) -> int:
    """Run the encoder node (console script)."""
    return run_node(EncoderNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
