"""Parameter specs of the sources: daq (hardware and files), encoder and sim_rig.

sim_rig's spec lives with the simulated rig in core, which reads it without ROS.
"""

from __future__ import annotations

from gerotor_ros.core.monitoring.config import TACH_SPECS
from gerotor_ros.core.params import ParamSet, ParamSpec
from gerotor_ros.core.rig.config import SIM_RIG_SPECS

DAQ_SPECS = ParamSet(
    [
        ParamSpec('backend', 'file', '', 'Where the samples come from', choices=('file', 'nidaqmx', 'sounddevice')),
        ParamSpec('channel_map', ['accel_x:m/s^2:0:1.0', 'tach:V:1:1.0'], '', 'name:unit:source[:scale[:sensitivity_mv]] per channel (docs/nodes.md, "daq")'),
        ParamSpec('file', 'recording.wav', '', 'Recording for the file back end (.wav, .flac, .tdms, .csv, .mat)'),
        ParamSpec('sample_rate_hz', 51200.0, 'Hz', 'Sample rate (hardware; files without their own rate); 0 = from the file', 0.0, 1e7),
        ParamSpec('block_size', 1024, 'samples', 'Samples per daq/frames message', 16, 65536),
        ParamSpec('rate_factor', 1.0, '', 'File back end: speed relative to real time', 0.01, 1000.0),
        ParamSpec('loop', False, '', 'File back end: start again at the end (stamps keep counting)'),
        ParamSpec('device', '', '', 'Sound card name (sounddevice); empty = default'),
        ParamSpec('frame_id', 'pump_housing', '', 'header.frame_id of the frames'),
        ParamSpec('wait_for_subscribers', 0, '', 'File back end: start only when daq/frames has this many subscribers (at most 30 s)', 0, 1000),
    ]
)  # fmt: skip


ENCODER_SPECS = ParamSet(
    [
        ParamSpec('source', 'tach', '', 'Where the angle comes from', choices=('tach', 'serial', 'nidaqmx')),
        *TACH_SPECS,
        ParamSpec('serial_port', '/dev/ttyUSB0', '', 'Serial device of the counter (source serial)'),
        ParamSpec('serial_baud', 115200, 'baud', 'Serial line speed', 300, 10000000),
        ParamSpec('counts_per_rev', 4096, '', 'Counts per revolution (serial, nidaqmx: 4 x lines)', 1, 1 << 30),
        ParamSpec('counter', 'Dev1/ctr0', '', 'NI counter of the encoder (source nidaqmx)'),
        ParamSpec('encoder_lines', 1024, '', 'Lines of the encoder (source nidaqmx, x4 decoding)', 1, 1 << 24),
        ParamSpec('sample_clock', '/Dev1/ai/SampleClock', '', 'Sample clock terminal of the counter (source nidaqmx)'),
        ParamSpec('rate_hz', 1000.0, 'Hz', 'Encoder readings per second (source nidaqmx)', 1.0, 1e6),
    ]
)  # fmt: skip

__all__ = ['DAQ_SPECS', 'ENCODER_SPECS', 'SIM_RIG_SPECS']
