"""DAQ-like sensor signals from the model (docs/model.md, "From the model to a rig signal").

Housing accelerometers, microphone, tach and encoder, with anti-alias filtering and
decimation to the DAQ rate.

The model runs at the integration rate f_int = oversample * f_s (one RK4 step per sample);
everything physical is formed at f_int and low-pass filtered (linear-phase FIR, pass 0.4 f_s,
>= 100 dB stop band at 0.5 f_s) before decimation, as a delta-sigma ADC does. Tach, encoder
and ground truth are sampled at the DAQ instants and delayed by the FIR group delay so that all
channels stay aligned.

Every stage carries its state, and every random stream (bursts, noise of each channel) has a
generator of its own spawned from one seed: blocks of any size give the same samples as one run
(to floating-point rounding of the FFT convolution).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray
from scipy import signal as sps

from gerotor_ros.core.errors import ParameterError
from gerotor_ros.core.model.simulator import SimulationResult
from gerotor_ros.core.model.train import GearTrain
from gerotor_ros.core.stream import ChannelInfo

FloatArray = NDArray[np.float64]
DAQ_RATES_HZ = (25600.0, 51200.0, 102400.0)
"""Sample rates a simulated DAQ offers (Hz)."""
CHANNEL_UNITS = {
    'accel_x': 'm/s^2',
    'accel_y': 'm/s^2',
    'accel_z': 'm/s^2',
    'mic': 'Pa',
    'tach': 'V',
}


@dataclass(frozen=True)
class SensorParams:
    """Parameters of the synthetic transfer path and sensors (SI units).

    Attributes
    ----------
    sample_rate_hz : float
        DAQ rate, one of :data:`DAQ_RATES_HZ`.
    oversample : int
        Model steps per DAQ sample (integration rate / DAQ rate).
    mesh_angles_deg : tuple of float
        Directions of the lines of action of mesh 1-2 and 2-3 in the housing frame.
    housing_mass_kg : float
        Rigid-body (mass-line) term: acceleration = bearing force / mass.
    mode_frequencies_hz, mode_damping, mode_gains_x, mode_gains_y
        Structural modes of the housing (force to acceleration, 1/kg per mode and axis).
    lowpass_hz : float
        Second-order Butterworth roll-off of the housing above this frequency.
    pump_lever_m : float
        Lever that turns the fluctuating drag torque into a housing force.
    accel_noise_m_s2 : float
        Broadband sensor noise, RMS over the DAQ band.
    sensitivity_v_per_m_s2 : float
        IEPE sensitivity (for the channel info and quantisation).
    quantise : bool
        Round to a 24-bit converter over +-10 V.
    iepe_highpass_hz, mounted_resonance_hz, mounted_q
        IEPE coupling high-pass and the mounted resonance of the accelerometer.
    mic_gain_pa_per_m_s2, mic_highpass_hz, mic_noise_pa
        Microphone: radiation gain from the housing's acceleration (calibrated for about
        73 dBA at 700 rpm), radiation high-pass and background noise RMS.
    mic_mode_gain_ratio : float
        Gains of the local housing modes (``mode_frequencies_hz``) in the acoustic path,
        relative to the accelerometer's: the panel and bracket modes it sits on move
        little air.
    tach_high_v, tach_pulse_rev
        Once-per-revolution tach: pulse height and width (revolutions of the input shaft).
    encoder_lines : int
        Lines of the incremental encoder (x4 decoding).
    cavitation_enabled : bool
        Add bubble-collapse bursts locked to the pump chamber phase.
    cavitation_amplitude_m_s2 : float
        Burst amplitude at 700 rpm (grows linearly with speed up to the onset).
    cavitation_onset_rpm, cavitation_scale_rpm : float
        Above the onset the burst amplitude grows as exp((n - onset) / scale).
    """

    sample_rate_hz: float = 51200.0
    oversample: int = 4
    mesh_angles_deg: tuple[float, float] = (70.0, -40.0)
    housing_mass_kg: float = 4.0
    mode_frequencies_hz: tuple[float, ...] = (3200.0, 4800.0, 6500.0)
    mode_damping: float = 0.03
    mode_gains_x: tuple[float, ...] = (0.25, 0.35, 0.3)
    mode_gains_y: tuple[float, ...] = (0.3, 0.2, 0.35)
    lowpass_hz: float = 8000.0
    pump_lever_m: float = 0.03
    accel_noise_m_s2: float = 5e-3
    sensitivity_v_per_m_s2: float = 10.2e-3
    quantise: bool = False
    iepe_highpass_hz: float = 0.5
    mounted_resonance_hz: float = 27000.0
    mounted_q: float = 30.0
    mic_gain_pa_per_m_s2: float = 0.0082
    mic_highpass_hz: float = 200.0
    mic_noise_pa: float = 2e-3
    mic_mode_gain_ratio: float = 0.05
    tach_high_v: float = 5.0
    tach_pulse_rev: float = 0.03
    encoder_lines: int = 1024
    cavitation_enabled: bool = False
    cavitation_amplitude_m_s2: float = 10.0
    cavitation_onset_rpm: float = 2500.0
    cavitation_scale_rpm: float = 300.0

    def __post_init__(self) -> None:
        if self.sample_rate_hz not in DAQ_RATES_HZ:
            raise ParameterError(
                f'DAQ sample rate {self.sample_rate_hz:g} Hz is not one of '
                + ', '.join(f'{r:g}' for r in DAQ_RATES_HZ)
            )
        if self.oversample not in (2, 4, 8):
            raise ParameterError(f'oversample must be 2, 4 or 8, got {self.oversample}')
        if not len(self.mode_frequencies_hz) == len(self.mode_gains_x) == len(self.mode_gains_y):
            raise ParameterError(
                f'{len(self.mode_frequencies_hz)} housing modes but '
                f'{len(self.mode_gains_x)} gains: one gain per housing mode and axis is needed'
            )
        if max(self.mode_frequencies_hz) >= 0.45 * self.sample_rate_hz * self.oversample:
            raise ParameterError('housing modes must lie below 0.45 of the integration rate')
        if not 0 <= self.mic_mode_gain_ratio <= 10:
            raise ParameterError(
                f'mic_mode_gain_ratio must be in [0, 10], got {self.mic_mode_gain_ratio}'
            )
        if not 0 < self.tach_pulse_rev < 0.5:
            raise ParameterError(
                f'tach pulse width must be in (0, 0.5) rev, got {self.tach_pulse_rev}'
            )


def _mode_sos(f_hz: float, zeta: float, fs: float) -> FloatArray:
    """Biquad of s^2 / (s^2 + 2 zeta w s + w^2) (force -> acceleration), pre-warped at f."""
    w = 2 * fs * math.tan(math.pi * f_hz / fs)  # the digital peak stays at f
    zeros, poles, gain = sps.bilinear_zpk(
        [0.0, 0.0], np.roots([1.0, 2 * zeta * w, w * w]), 1.0, fs
    )
    return np.asarray(sps.zpk2sos(zeros, poles, gain))


def _housing_sos(params: SensorParams, gains: tuple[float, ...], fs: float) -> FloatArray:
    """Return 1/M + sum_r g_r H_r(z): mass line plus structural modes, as one sos cascade."""
    num = np.array([1.0 / params.housing_mass_kg])
    den = np.array([1.0])
    for f_hz, gain in zip(params.mode_frequencies_hz, gains):
        b, a = sps.sos2tf(_mode_sos(f_hz, params.mode_damping, fs))
        num = np.polyadd(np.polymul(num, a), gain * np.polymul(b, den))
        den = np.polymul(den, a)
    return np.asarray(sps.tf2sos(num, den))


def _resonance_sos(f_hz: float, q: float, fs: float) -> FloatArray:
    """Biquad of w^2 / (s^2 + w/q s + w^2): unit gain at DC, peak q at f."""
    w = 2 * fs * math.tan(math.pi * f_hz / fs)
    zeros, poles, gain = sps.bilinear_zpk([], np.roots([1.0, w / q, w * w]), w * w, fs)
    return np.asarray(sps.zpk2sos(zeros, poles, gain))


class _Sos:
    """A stateful second-order-section filter on one channel."""

    def __init__(self, sos: FloatArray) -> None:
        self.sos = np.ascontiguousarray(sos, dtype=np.float64)
        self.zi = np.zeros((self.sos.shape[0], 2))

    def __call__(self, x: FloatArray) -> FloatArray:
        y, self.zi = sps.sosfilt(self.sos, x, zi=self.zi)
        return np.asarray(y)


class FirDecimator:
    """Linear-phase FIR low-pass and decimation by ``factor`` with carried state.

    Output sample k is the filter output at input index ``factor * k + factor - 1``, so it
    lags the input by :attr:`delay_out` output samples.
    """

    def __init__(self, factor: int, fs_in: float, channels: int) -> None:
        fs_out = fs_in / factor
        taps = 64 * factor + 1  # (taps - 1) / 2 is a multiple of factor: integer output delay
        while True:
            h = sps.firwin(taps, [0.45 * fs_out], fs=fs_in, window=('kaiser', 10.0))
            w, resp = sps.freqz(h, worN=8192, fs=fs_in)
            stop = np.max(np.abs(resp[w >= 0.5 * fs_out]))
            if stop < 1e-5 or taps > 2048:
                break
            taps += 16 * factor
        self.h = h
        self.factor = factor
        self.delay_out = (taps - 1) // 2 // factor
        self.stopband_db = 20 * math.log10(stop)
        self._history = np.zeros((taps - 1, channels))
        self._phase = 0  # input samples consumed modulo factor

    def __call__(self, x: FloatArray) -> FloatArray:
        """Filter ``x`` (shape (n, channels)) and return the decimated samples."""
        data = np.concatenate([self._history, x])
        y = sps.oaconvolve(data, self.h[:, None], mode='valid', axes=0)
        # y[i] is the output at input index (len(history) + i) - (taps - 1) + ... i.e. x index i.
        first = (self.factor - 1 - self._phase) % self.factor
        out = y[first :: self.factor]
        self._phase = (self._phase + x.shape[0]) % self.factor
        self._history = data[-(self.h.size - 1) :]
        return np.asarray(out)


@dataclass
class DaqBlock:
    """One block of DAQ samples and the matching ground truth.

    Attributes
    ----------
    samples : ndarray, shape (n, channels)
        Channel values in the order of ``channels`` (float64; published as float32).
    truth : dict of str to ndarray
        Model quantities at the same instants: ``dte12_m``, ``dte23_m``, ``contact12``,
        ``contact23``, ``a12_m_s2``, ``omega1_rad_s``, ``theta1_rad``, ``theta2_rad``,
        ``theta3_rad``, ``encoder_rad``.
    """

    samples: FloatArray
    truth: dict[str, FloatArray] = field(default_factory=dict)


TRUTH_KEYS = ('dte12_m', 'dte23_m', 'contact12', 'contact23', 'a12_m_s2', 'omega1_rad_s',
              'theta1_rad', 'theta2_rad', 'theta3_rad')  # fmt: skip


class SensorChain:
    """Turn model output at the integration rate into DAQ blocks (streaming).

    Parameters
    ----------
    params : SensorParams
        Transfer path and sensor settings.
    train : GearTrain
        The model's derived quantities (static mesh force, rotor lobes).
    channels : sequence of str
        DAQ channels to produce, subset of :data:`CHANNEL_UNITS` keys.
    seed : int
        Seed of every random stream.
    """

    def __init__(
        self, params: SensorParams, train: GearTrain, channels: list[str], seed: int
    ) -> None:
        unknown = [c for c in channels if c not in CHANNEL_UNITS]
        if unknown or not channels:
            raise ParameterError(
                f'unknown or no DAQ channels {unknown or channels}; use {list(CHANNEL_UNITS)}'
            )
        self.p = params
        self.train = train
        self.channels = list(channels)
        self.fs = params.sample_rate_hz
        self.fs_int = params.sample_rate_hz * params.oversample
        streams = np.random.SeedSequence(seed).spawn(8)
        self._rng_burst = np.random.default_rng(streams[0])
        self._rng_noise = {
            name: np.random.default_rng(streams[1 + i]) for i, name in enumerate(CHANNEL_UNITS)
        }
        self._axes = {'accel_x': 0.0, 'accel_y': 90.0, 'accel_z': 45.0}
        gains = {
            'accel_x': params.mode_gains_x,
            'accel_y': params.mode_gains_y,
            'accel_z': params.mode_gains_x,
        }
        lowpass = sps.butter(2, params.lowpass_hz, fs=self.fs_int, output='sos')
        iepe = sps.butter(1, params.iepe_highpass_hz, 'highpass', fs=self.fs_int, output='sos')
        mount = _resonance_sos(params.mounted_resonance_hz, params.mounted_q, self.fs_int)
        band = sps.butter(2, [3000.0, 8000.0], 'bandpass', fs=self.fs_int, output='sos')
        mic_hp = sps.butter(1, params.mic_highpass_hz, 'highpass', fs=self.fs_int, output='sos')
        # Every path is linear: fold each one into a single cascade so a block costs one
        # sosfilt call per path (force -> sensor output, burst -> sensor output).
        self._force_path: dict[str, _Sos] = {}
        self._burst_path: dict[str, _Sos] = {}
        for axis in self._axes:
            housing = np.vstack([_housing_sos(params, gains[axis], self.fs_int), lowpass])
            self._force_path[axis] = _Sos(np.vstack([housing, iepe, mount]))
            self._burst_path[axis] = _Sos(np.vstack([band, iepe, mount]))
        radiating = tuple(params.mic_mode_gain_ratio * g for g in gains['accel_x'])
        housing_x = np.vstack([_housing_sos(params, radiating, self.fs_int), lowpass])
        self._mic_force = _Sos(np.vstack([housing_x, mic_hp]))
        # The bursts ring the same local 3-8 kHz modes: they radiate as weakly.
        mic_band = band.copy()
        mic_band[0, :3] *= params.mic_mode_gain_ratio  # numerator of the first section
        self._mic_burst = _Sos(np.vstack([mic_band, mic_hp]))
        self._analog = [c for c in self.channels if c != 'tach']
        self.decimator = FirDecimator(params.oversample, self.fs_int, max(len(self._analog), 1))
        self._delay = self.decimator.delay_out
        self._late: dict[str, FloatArray] = {k: np.zeros(self._delay) for k in TRUTH_KEYS}
        self._burst_carry = np.zeros(0)
        self._burst_len = int(round(6e-4 * self.fs_int))
        self._band_gain = math.sqrt(0.5 * self.fs_int / 5000.0)
        self._chamber_count: int | None = None
        self._index = 0  # integration-rate samples consumed

    def _cavitation(self, rec: SimulationResult) -> FloatArray:
        """Return the burst excitation at the integration rate for this record."""
        n = rec.t.size
        out = np.zeros(n + self._burst_len * 4)
        carry = self._burst_carry
        out[: carry.size] += carry
        p = self.p
        phase = rec['thetap_rad'] * self.train.params.rotor_lobes / (2 * np.pi)
        count = np.floor(phase).astype(np.int64)
        if self._chamber_count is None:
            self._chamber_count = int(count[0])
        events = np.flatnonzero(np.diff(np.concatenate([[self._chamber_count], count])) > 0)
        self._chamber_count = int(count[-1])
        if p.cavitation_enabled:
            rpm = rec['omega1_rad_s'] * 60 / (2 * np.pi)
            window = np.exp(
                -0.5
                * ((np.arange(self._burst_len) - self._burst_len / 2) / (self._burst_len / 6)) ** 2
            )
            for i in events:
                speed = float(rpm[i])
                amp = p.cavitation_amplitude_m_s2 * min(speed, p.cavitation_onset_rpm) / 700.0
                if speed > p.cavitation_onset_rpm:
                    amp *= math.exp((speed - p.cavitation_onset_rpm) / p.cavitation_scale_rpm)
                rng = self._rng_burst
                for _ in range(1 + int(rng.poisson(1.5))):
                    # Jitter of a few percent of a chamber period, capped to the carry buffer.
                    jitter = abs(rng.normal(0.0, 0.02 * self.fs_int / max(speed / 10.0, 1.0)))
                    start = i + int(min(jitter, 2 * self._burst_len))
                    weight = float(rng.lognormal(0.0, 0.5))
                    # Scaled so that ``amp`` is the burst amplitude inside the 3-8 kHz band.
                    burst = (
                        amp
                        * weight
                        * self._band_gain
                        * window
                        * rng.standard_normal(self._burst_len)
                    )
                    end = min(start + self._burst_len, out.size)
                    out[start:end] += burst[: end - start]
        self._burst_carry = out[n:].copy()
        return out[:n]

    def process(self, rec: SimulationResult) -> DaqBlock:
        """Turn ``oversample * n`` model rows into ``n`` DAQ samples.

        Raises
        ------
        ParameterError
            If the record length is not a multiple of the oversampling factor.
        """
        p = self.p
        if rec.t.size % p.oversample:
            raise ParameterError(f'model rows ({rec.t.size}) must be a multiple of {p.oversample}')
        w_static = self.train.static_mesh_force_n
        w12 = rec['w12_n'] - w_static
        w23 = rec['w23_n'] - w_static
        drag = (rec['drag_torque_nm'] - self.train.params.drag_torque_nm) / p.pump_lever_m
        burst = self._cavitation(rec)
        bursts = p.cavitation_enabled
        analog = []
        for name in self._analog:
            if name == 'mic':
                axis = 0.0
            else:
                axis = self._axes[name]
            force = (w12 * math.cos(math.radians(p.mesh_angles_deg[0] - axis))
                     + w23 * math.cos(math.radians(p.mesh_angles_deg[1] - axis))
                     + drag * math.cos(math.radians(axis - 30.0)))  # fmt: skip
            if name == 'mic':
                # Sound radiated by the housing surface (its own acoustic path).
                radiated = self._mic_force(force) + (self._mic_burst(burst) if bursts else 0.0)
                analog.append(p.mic_gain_pa_per_m_s2 * radiated)
            else:
                out = self._force_path[name](force)
                analog.append(out + self._burst_path[name](burst) if bursts else out)
        n_out = rec.t.size // p.oversample
        columns: dict[str, FloatArray] = {}
        if analog:
            decimated = self.decimator(np.column_stack(analog))
            for k, name in enumerate(self._analog):
                columns[name] = decimated[:, k]
        for name in self._analog:
            noise = p.mic_noise_pa if name == 'mic' else p.accel_noise_m_s2
            columns[name] = columns[name] + noise * self._rng_noise[name].standard_normal(n_out)
            if p.quantise and name != 'mic':
                lsb = 20.0 / 2**24 / p.sensitivity_v_per_m_s2
                columns[name] = np.round(columns[name] / lsb) * lsb
        # Tach, encoder and truth at the DAQ instants, delayed like the filtered channels.
        pick = slice(p.oversample - 1, None, p.oversample)
        truth = {}
        omega = rec['omega1_rad_s'][pick][0]
        z = self.train.params
        rates = {
            'theta1_rad': omega,
            'theta2_rad': omega * z.teeth_input / z.teeth_idler,
            'theta3_rad': omega * z.teeth_input / z.teeth_output,
        }
        for key in TRUTH_KEYS:
            truth[key] = self._delayed(key, rec[key][pick], rates.get(key, 0.0))
        theta = truth['theta1_rad']
        if 'tach' in self.channels:
            frac = np.mod(theta / (2 * np.pi), 1.0)
            columns['tach'] = np.where(frac < p.tach_pulse_rev, p.tach_high_v, 0.0)
        counts = np.floor(theta * 4 * p.encoder_lines / (2 * np.pi))
        truth['encoder_rad'] = counts * (2 * np.pi) / (4 * p.encoder_lines)
        self._index += rec.t.size
        return DaqBlock(np.column_stack([columns[c] for c in self.channels]), truth)

    def _delayed(self, key: str, x: FloatArray, rate: float = 0.0) -> FloatArray:
        """Delay ``x`` by the FIR delay; before the first sample, extrapolate at ``rate``/s."""
        if self._delay == 0:
            return x
        if self._index == 0:
            back = np.arange(self._delay, 0, -1) / self.fs
            self._late[key] = x[0] - rate * back
        data = np.concatenate([self._late[key], x])
        self._late[key] = data[-self._delay :]
        return data[: x.size]

    @property
    def delay_s(self) -> float:
        """Return the anti-alias filter delay that all channels share (s)."""
        return self._delay / self.fs


def channel_info(channels: list[str], params: SensorParams) -> tuple[ChannelInfo, ...]:
    """Return the ``daq/info`` channel entries (name, unit, sensitivity)."""
    out = []
    for name in channels:
        sens: tuple[float | None, str | None] = (None, None)
        if name.startswith('accel'):
            sens = (params.sensitivity_v_per_m_s2 * 1e3, 'mV/(m/s^2)')
        elif name == 'mic':
            sens = (50.0, 'mV/Pa')
        out.append(ChannelInfo(name, CHANNEL_UNITS[name], *sens))
    return tuple(out)
