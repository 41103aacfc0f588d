"""Parameter specs of the sources: daq (hardware and files), encoder and sim_rig."""

from __future__ import annotations

from gerotor_ros.core.model_params import MODEL_SPECS
from gerotor_ros.core.params import ParamSet, ParamSpec
from gerotor_ros.specs.shared import TACH_SPECS

DAQ_SPECS = ParamSet(
    [
        ParamSpec('backend', 'file', '', 'Where the samples come from', choices=('file', 'nidaqmx', 'sounddevice')),
        ParamSpec('channel_map', ['accel_x:m/s^2:0:1.0', 'tach:V:1:1.0'], '', 'name:unit:source[:scale[:sensitivity_mv]] per channel (README, "daq")'),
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


SIM_RIG_SPECS = ParamSet(
    [
        ParamSpec('sample_rate_hz', 51200.0, 'Hz', 'DAQ sample rate: 25600, 51200 or 102400', 25600.0, 102400.0),
        ParamSpec('block_size', 1024, 'samples', 'Samples per daq/frames message', 16, 65536),
        ParamSpec('channels', ['accel_x', 'accel_y', 'mic', 'tach'], '', 'DAQ channels (accel_x, accel_y, accel_z, mic, tach)'),
        ParamSpec('frame_id', 'pump_housing', '', 'header.frame_id of the frames'),
        ParamSpec('rate_factor', 1.0, '', 'Speed of the simulation relative to real time', 0.01, 100.0),
        ParamSpec('duration_s', 0.0, 's', 'Stop after this much simulated time (0 = run until stopped)', 0.0, 1e7),
        ParamSpec('seed', 0, '', 'Seed of every random stream (same seed, same data)', 0, 2**31 - 1),
        ParamSpec('input_speed_rpm', 700.0, 'rpm', 'Input shaft speed (start of a ramp)', 1.0, 20000.0),
        ParamSpec('ramp_end_rpm', 0.0, 'rpm', 'Speed at the end of a ramp (0 = constant speed)', 0.0, 20000.0),
        ParamSpec('ramp_start_s', 0.0, 's', 'Simulated time at which the ramp starts', 0.0, 1e7),
        ParamSpec('ramp_duration_s', 10.0, 's', 'Duration of the ramp', 1e-3, 1e7),
        ParamSpec('encoder_rate_hz', 500.0, 'Hz', 'Rate of encoder/joint_states readings', 1.0, 10000.0),
        ParamSpec('publish_truth', True, '', 'Publish model ground truth on sim/truth'),
        ParamSpec('wait_for_subscribers', 0, '', 'Start only when daq/frames has this many subscribers (at most 30 s)', 0, 1000),
        ParamSpec('accel_noise_m_s2', 5e-3, 'm/s^2', 'Accelerometer noise RMS', 0.0, 100.0),
        ParamSpec('quantise', False, '', 'Round accelerations to a 24-bit +-10 V converter'),
        ParamSpec('mic_gain_pa_per_m_s2', 0.0082, 'Pa/(m/s^2)', 'Sound radiated per housing acceleration', 0.0, 10.0),
        ParamSpec('housing_mass_kg', 4.0, 'kg', 'Mass line of the housing transfer path', 0.01, 1000.0),
        ParamSpec('housing_modes_hz', [3200.0, 4800.0, 6500.0], 'Hz', 'Local housing modes the accelerometers see (three)', 500.0, 20000.0),
        ParamSpec('housing_mode_damping', 0.03, '', 'Damping ratio of the housing modes', 0.005, 0.5),
        ParamSpec('tach_pulse_rev', 0.03, 'rev', 'Width of the once-per-revolution tach pulse', 0.001, 0.49),
        ParamSpec('encoder_lines', 1024, '', 'Lines of the input-shaft encoder (x4 decoding)', 1, 1 << 20),
        ParamSpec('cavitation_enabled', False, '', 'Add bubble-collapse bursts locked to the chamber phase'),
        ParamSpec('cavitation_amplitude_m_s2', 10.0, 'm/s^2', 'Burst amplitude in 3-8 kHz at 700 rpm', 0.0, 1e5),
        ParamSpec('cavitation_onset_rpm', 2500.0, 'rpm', 'Speed above which bursts grow exponentially', 0.0, 1e5),
        ParamSpec('cavitation_scale_rpm', 300.0, 'rpm', 'e-folding speed of the burst growth', 1.0, 1e5),
        *MODEL_SPECS.prefixed('model'),
    ]
)  # fmt: skip
