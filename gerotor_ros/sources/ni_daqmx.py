"""NI-DAQmx as a source: hardware-timed continuous acquisition on an NI device.

Named ``ni_daqmx`` so that ``import nidaqmx`` still finds NI's package. The channel plans
need only the ``nidaqmx`` package (not the driver), so they can be checked without hardware.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from typing import Any

import numpy as np

from gerotor_ros.sources.base import FloatArray, SourceBase
from gerotor_ros.sources.channels import ChannelSpec, scales, stream_info
from gerotor_ros.sources.errors import SourceError

READ_TIMEOUT_S = 10.0
"""How long one block read waits for the device before it fails."""


def nidaqmx_plan(
    channels: Sequence[ChannelSpec], fs: float, iepe_current_a: float = 0.004
) -> list[dict[str, Any]]:
    """Return the NI-DAQmx channel configuration of ``channels`` (no driver needed).

    Accelerometers (unit m/s^2) are IEPE accelerometer channels with internal current
    excitation and their sensitivity; microphones (Pa) are IEPE microphone channels; anything
    else (the tach) is a plain voltage input.

    Parameters
    ----------
    channels : sequence of ChannelSpec
        ``source`` is the physical channel (``Dev1/ai0``); ``sensitivity_mv`` in mV per unit.
    fs : float
        Sample rate (Hz); not used by the channels themselves.
    iepe_current_a : float
        IEPE excitation current (A).

    Returns
    -------
    list of dict
        Per channel: ``method`` (the nidaqmx ``add_ai_*`` method), ``physical_channel`` and
        ``kwargs`` (its keyword arguments).

    Raises
    ------
    SourceError
        If an accelerometer has no sensitivity.
    """
    import nidaqmx.constants as c

    plan = []
    for ch in channels:
        if ch.unit == 'm/s^2':
            if not ch.sensitivity_mv > 0:
                raise SourceError(
                    f'channel {ch.name}: an IEPE accelerometer needs its sensitivity '
                    '(mV per m/s^2)'
                )
            full_scale = 5000.0 / ch.sensitivity_mv  # +-5 V input range, in m/s^2
            kwargs = dict(
                name_to_assign_to_channel=ch.name,
                min_val=-full_scale,
                max_val=full_scale,
                units=c.AccelUnits.METERS_PER_SECOND_SQUARED,
                sensitivity=ch.sensitivity_mv * 9.80665,  # DAQmx takes mV/g
                sensitivity_units=c.AccelSensitivityUnits.MILLIVOLTS_PER_G,
                current_excit_source=c.ExcitationSource.INTERNAL,
                current_excit_val=iepe_current_a,
            )
            plan.append(
                {'method': 'add_ai_accel_chan', 'physical_channel': ch.source, 'kwargs': kwargs}
            )
        elif ch.unit == 'Pa':
            kwargs = dict(
                name_to_assign_to_channel=ch.name,
                units=c.SoundPressureUnits.PA,
                mic_sensitivity=ch.sensitivity_mv or 50.0,
                max_snd_press_level=140.0,
                current_excit_source=c.ExcitationSource.INTERNAL,
                current_excit_val=iepe_current_a,
            )
            plan.append(
                {
                    'method': 'add_ai_microphone_chan',
                    'physical_channel': ch.source,
                    'kwargs': kwargs,
                }
            )
        else:
            kwargs = dict(name_to_assign_to_channel=ch.name, min_val=-10.0, max_val=10.0)
            plan.append(
                {'method': 'add_ai_voltage_chan', 'physical_channel': ch.source, 'kwargs': kwargs}
            )
    return plan


def nidaqmx_encoder_plan(
    counter: str, lines: int, rate_hz: float, clock_source: str
) -> dict[str, Any]:
    """Return the NI-DAQmx configuration of an angular encoder on ``counter`` (no driver needed).

    x4 quadrature decoding in radians, sampled by ``clock_source`` (a counter input needs an
    external sample clock, e.g. ``/Dev1/ai/SampleClock`` of a running AI task) at ``rate_hz``.

    Parameters
    ----------
    counter : str
        Counter input (``Dev1/ctr0``).
    lines : int
        Encoder lines (pulses) per revolution.
    rate_hz : float
        Sample rate of the counter (Hz).
    clock_source : str
        Terminal of the sample clock.

    Returns
    -------
    dict
        ``channel``: keyword arguments of ``add_ci_ang_encoder_chan``; ``timing``: of
        ``cfg_samp_clk_timing``.

    Raises
    ------
    SourceError
        If ``lines`` < 1.
    """
    import nidaqmx.constants as c

    if lines < 1:
        raise SourceError(f'encoder lines must be >= 1, got {lines}')
    return {
        'channel': dict(
            counter=counter,
            decoding_type=c.EncoderType.X_4,
            units=c.AngleUnits.RADIANS,
            pulses_per_rev=lines,
            initial_angle=0.0,
        ),
        'timing': dict(
            rate=rate_hz,
            source=clock_source,
            sample_mode=c.AcquisitionType.CONTINUOUS,
            samps_per_chan=max(int(rate_hz), 1000),
        ),
    }


class NidaqmxSource(SourceBase):
    """Hardware-timed continuous acquisition on an NI-DAQmx device.

    The task is created and configured here (so a missing driver or a wrong channel shows at
    once); the sample clock runs from :meth:`start`.

    Parameters
    ----------
    channels : sequence of ChannelSpec
        Physical channels, units and sensitivities (see :func:`nidaqmx_plan`); ``scale``
        multiplies what DAQmx returns (already in the channel's unit).
    fs : float
        Sample rate (Hz).
    block_size : int
        Samples per block.

    Raises
    ------
    SourceError
        If the nidaqmx package or the NI-DAQmx driver is missing, or the device refuses the
        configuration.
    """

    def __init__(self, channels: Sequence[ChannelSpec], fs: float, block_size: int) -> None:
        try:
            import nidaqmx
            from nidaqmx.constants import AcquisitionType
            from nidaqmx.errors import DaqError, DaqNotFoundError
            from nidaqmx.stream_readers import AnalogMultiChannelReader
        except ImportError:
            raise SourceError(
                'the nidaqmx back end needs the nidaqmx package: pip install nidaqmx'
            ) from None
        self.channels = list(channels)
        self._daq_error = DaqError
        try:
            # The driver first: without it nothing else matters.
            self.task = nidaqmx.Task()
        except DaqNotFoundError:
            raise SourceError(
                'NI-DAQmx driver not found: install it from ni.com '
                '(Linux: python -m nidaqmx installdriver)'
            ) from None
        try:
            plan = nidaqmx_plan(self.channels, fs)
        except SourceError:
            self.task.close()
            raise
        try:
            for entry in plan:
                getattr(self.task.ai_channels, entry['method'])(
                    entry['physical_channel'], **entry['kwargs']
                )
            # A buffer of 8 blocks: the reader thread may fall a little behind.
            self.task.timing.cfg_samp_clk_timing(
                fs, sample_mode=AcquisitionType.CONTINUOUS, samps_per_chan=8 * block_size
            )
            self.reader = AnalogMultiChannelReader(self.task.in_stream)
        except DaqError as exc:
            self.task.close()
            raise SourceError(f'NI-DAQmx could not start the acquisition: {exc}') from None
        self.fs = fs
        self.block_size = block_size
        self.info = stream_info(self.channels, fs, block_size, 'nidaqmx')
        self._scales = scales(self.channels)
        # DAQmx reads channel-major into a buffer it does not allocate.
        self._buffer = np.empty((len(self.channels), block_size))

    def _start(self) -> None:
        try:
            self.task.start()
        except self._daq_error as exc:
            self.task.close()
            self._closed = True  # released: close() has nothing left to do
            raise SourceError(f'NI-DAQmx could not start the acquisition: {exc}') from None

    def read(self) -> FloatArray:
        """Block until the next block is acquired; return it calibrated (block_size, channels).

        Raises
        ------
        nidaqmx.errors.DaqError
            If the device stops or does not deliver within ``READ_TIMEOUT_S``.
        """
        self.reader.read_many_sample(
            self._buffer, number_of_samples_per_channel=self.block_size, timeout=READ_TIMEOUT_S
        )
        return np.asarray(self._buffer.T * self._scales)

    def blocks(self) -> Iterator[FloatArray]:
        """Yield the live stream block by block until the source is closed."""
        self.start()
        while not self._closed:
            yield self.read()

    def _close(self) -> None:
        self.task.close()
