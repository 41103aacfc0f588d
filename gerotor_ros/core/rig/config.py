"""Parameters of the simulated rig: the sim_rig node's spec, read by every ROS-free rig run.

DAQ, sensor chain, scenario, and the dynamic model's parameter set under ``model.``.
"""

from __future__ import annotations

from gerotor_ros.core.model.params import MODEL_SPECS
from gerotor_ros.core.params import ParamSet, ParamSpec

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
