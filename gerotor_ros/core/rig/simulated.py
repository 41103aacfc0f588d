"""A simulated rig: the dynamic model and the sensor chain, producing DAQ blocks on demand."""

from __future__ import annotations

from typing import Any

from gerotor_ros.core.errors import ParameterError
from gerotor_ros.core.model.params import ModelParams
from gerotor_ros.core.model.profile import SpeedProfile
from gerotor_ros.core.model.simulator import Simulator
from gerotor_ros.core.model.train import build_gear_train
from gerotor_ros.core.rig.config import SIM_RIG_SPECS
from gerotor_ros.core.rig.sensors import DaqBlock, SensorChain, SensorParams, channel_info
from gerotor_ros.core.stream import StreamInfo


class SimulatedRig:
    """Stream DAQ blocks of a simulated pump.

    Parameters
    ----------
    model : ModelParams
        Gear-train model parameters.
    sensors : SensorParams
        Transfer path, sensors and DAQ rate.
    profile : SpeedProfile
        Reference input speed.
    channels : list of str
        DAQ channels in column order.
    block_size : int
        Samples per block.
    seed : int
        Seed of all random streams; the same seed and parameters give identical blocks.
    """

    def __init__(
        self,
        model: ModelParams,
        sensors: SensorParams,
        profile: SpeedProfile,
        channels: list[str],
        block_size: int,
        seed: int,
    ) -> None:
        if not 16 <= block_size <= 1 << 20:
            raise ParameterError(f'block size must be in [16, 1048576] samples, got {block_size}')
        self.model = model
        self.sensors = sensors
        self.profile = profile
        self.block_size = block_size
        self.seed = seed
        self.train = build_gear_train(model)
        fs_int = sensors.sample_rate_hz * sensors.oversample
        # One RK4 step per integration-rate sample: the sensor chain sees every step.
        self.simulator = Simulator(model, profile, fs_int, 1, self.train)
        self.chain = SensorChain(sensors, self.train, channels, seed)
        self.blocks = 0

    @property
    def next_index(self) -> int:
        """Return the DAQ sample index of the next block's first sample."""
        return self.blocks * self.block_size

    def next_block(self) -> DaqBlock:
        """Simulate and return the next block."""
        rec = self.simulator.run(self.block_size * self.sensors.oversample)
        self.blocks += 1
        return self.chain.process(rec)

    def stream_info(self, extra: dict[str, Any] | None = None) -> StreamInfo:
        """Return the ``daq/info`` description (with model parameters and operating point)."""
        channels = channel_info(self.chain.channels, self.sensors)
        p = self.profile
        document: dict[str, Any] = {
            'model': self.model.as_dict(),
            'operating_point': {
                'input_speed_rpm': p.start_rpm,
                'ramp_end_rpm': p.end_rpm,
                'ramp_start_s': p.ramp_start_s,
                'ramp_duration_s': p.ramp_duration_s,
                'fluctuation_factor': self.model.fluctuation_factor,
                'drag_torque_nm': self.model.drag_torque_nm,
                'half_backlash_m': self.model.half_backlash_12_m,
            },
            'gear_teeth': [
                self.model.teeth_input,
                self.model.teeth_idler,
                self.model.teeth_output,
            ],
            'rotor_lobes': self.model.rotor_lobes,
            'tach_pulses_per_rev': 1,
            'filter_delay_s': self.chain.delay_s,
            'seed': self.seed,
            'cavitation_enabled': self.sensors.cavitation_enabled,
        }
        document.update(extra or {})
        return StreamInfo(self.sensors.sample_rate_hz, self.block_size, channels, 'sim', document)


def build_rig(values: dict[str, Any]) -> SimulatedRig:
    """Return the :class:`SimulatedRig` described by validated ``sim_rig`` parameter values."""
    model = ModelParams.from_mapping(SIM_RIG_SPECS.section(values, 'model'))
    sensors = SensorParams(
        sample_rate_hz=values['sample_rate_hz'],
        accel_noise_m_s2=values['accel_noise_m_s2'],
        quantise=values['quantise'],
        mic_gain_pa_per_m_s2=values['mic_gain_pa_per_m_s2'],
        housing_mass_kg=values['housing_mass_kg'],
        mode_frequencies_hz=tuple(values['housing_modes_hz']),
        mode_damping=values['housing_mode_damping'],
        tach_pulse_rev=values['tach_pulse_rev'],
        encoder_lines=values['encoder_lines'],
        cavitation_enabled=values['cavitation_enabled'],
        cavitation_amplitude_m_s2=values['cavitation_amplitude_m_s2'],
        cavitation_onset_rpm=values['cavitation_onset_rpm'],
        cavitation_scale_rpm=values['cavitation_scale_rpm'],
    )
    if values['ramp_end_rpm'] > 0:
        profile = SpeedProfile(
            values['input_speed_rpm'],
            values['ramp_end_rpm'],
            values['ramp_start_s'],
            values['ramp_duration_s'],
        )
    else:
        profile = SpeedProfile(values['input_speed_rpm'])
    return SimulatedRig(
        model, sensors, profile, list(values['channels']), values['block_size'], values['seed']
    )
