"""The per-channel monitoring chain: order tracking, TSA per shaft, bands, envelope, indicators.

One :class:`ChannelMonitor` follows one vibration or sound channel; an :class:`AngleSource`
(tach pulses or encoder readings) shared by all channels supplies the input-shaft angle.
Both carry their state explicitly: feeding the stream in blocks of any size gives the same
features as one batch call.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from gerotor_ros.core.errors import SignalError
from gerotor_ros.core.monitoring.config import MonitorConfig
from gerotor_ros.core.signal import indicators as ind
from gerotor_ros.core.signal.bands import hann_power_from_rfft
from gerotor_ros.core.signal.hf_sync import (
    CAVITATION_WINDOW_S,
    ChamberStats,
    band_oversampling,
    band_signal,
    high_band_indicators,
)
from gerotor_ros.core.signal.order import (
    AngleClock,
    FilteredSamples,
    OrderResampler,
    PrefilterFir,
    TachDetector,
    anti_alias_cutoff_hz,
    anti_alias_fir,
    pulse_angles,
    train_shafts,
)
from gerotor_ros.core.signal.spectra import (
    band_envelope_spectrum,
    harmonic_amplitudes,
    line_amplitude,
    line_to_floor,
    mesh_harmonic_rms,
)
from gerotor_ros.core.signal.tsa import SynchronousAverager, gear_signals, order_spectrum

FloatArray = NDArray[np.float64]


class AngleSource:
    """Input-shaft angle from a tach channel or from encoder readings.

    Parameters
    ----------
    fs : float
        Sample rate of the DAQ stream (Hz).
    pulses_per_rev : int
        Tach pulses per input revolution (tach mode).
    """

    def __init__(self, fs: float, pulses_per_rev: int = 1, **tach: float) -> None:
        self.fs = fs
        self.ppr = pulses_per_rev
        self.detector = TachDetector(fs, **tach)
        self.clock = AngleClock()
        self.pulses = 0
        self._needed: dict[int, float] = {}

    def release(self, owner: object, theta: float) -> None:
        """Say that ``owner`` needs no knot below angle ``theta`` any more.

        Knots are dropped below the smallest angle any owner (a channel monitor sharing this
        source) still needs, so memory stays flat over a long run.
        """
        self._needed[id(owner)] = theta
        self.clock.drop_before(min(self._needed.values()))

    def add_tach(self, x: NDArray[np.floating]) -> int:
        """Feed tach samples; return the number of new pulses."""
        edges = self.detector.update(x)
        if edges.size:
            self.clock.add(edges, pulse_angles(edges.size, self.pulses, self.ppr))
            self.pulses += edges.size
        return int(edges.size)

    def add_encoder(self, t: FloatArray, theta: FloatArray) -> None:
        """Feed encoder readings: times (s, stream clock) and unwrapped input angles (rad)."""
        self.clock.add(t, theta)

    def speed_rpm(self, t0: float, t1: float) -> float:
        """Return the mean input speed over [t0, t1] from the knots around it (rpm), or NaN."""
        t, theta = self.clock.t, self.clock.theta
        if t.size < 2:
            return math.nan
        i0 = max(int(np.searchsorted(t, t0)) - 1, 0)
        i1 = min(int(np.searchsorted(t, t1)), t.size - 1)
        if i1 <= i0:
            return math.nan
        return float((theta[i1] - theta[i0]) / (t[i1] - t[i0]) * 60 / (2 * np.pi))


@dataclass
class FrameFeatures:
    """Order-domain levels, shape and envelope indicators of one analysis frame of one channel."""

    start_index: int
    speed_rpm: float
    values: dict[str, float] = field(default_factory=dict)


@dataclass
class TsaFeatures:
    """One completed TSA record of one shaft."""

    shaft: str
    n_averages: int
    speed_rpm: float
    end_time_s: float
    tsa: FloatArray
    orders: FloatArray
    values: dict[str, float] = field(default_factory=dict)


class ChannelMonitor:
    """Online monitoring of one channel (unit ``u``: m/s^2 or Pa).

    Call :meth:`add_samples` with each block, then :meth:`tsa_records` and
    :meth:`frames` collect what became complete. Frames need the speed; a frame for which
    no speed is known yet is reported with NaN speed and without rms0 / envelope values.
    """

    def __init__(self, fs: float, config: MonitorConfig, angle: AngleSource) -> None:
        self.fs = fs
        self.config = config
        self.angle = angle
        self.frame_length = max(16, int(round(config.frame_s * fs)))
        self._frame_freqs = np.asarray(np.fft.rfftfreq(self.frame_length, 1 / fs), np.float64)
        low, high = config.envelope_band_hz
        # Every frame has frame_length samples: the high band's bins are chosen once.
        self._hf_bins = (self._frame_freqs >= low) & (self._frame_freqs < high)
        self._band_oversampling = band_oversampling(fs)
        # The cavitation index pools the chamber statistics of about a second of frames.
        self._chamber_window: deque[ChamberStats] = deque(
            maxlen=max(1, round(CAVITATION_WINDOW_S / config.frame_s))
        )
        self._buffer = np.empty(0)
        self._buffer_start = 0
        self.shafts = train_shafts(config.teeth)
        # One anti-alias FIR per channel, designed for the slowest shaft, feeds every resampler.
        slowest = min(self.shafts, key=lambda s: s.ratio)
        self._prefilter = PrefilterFir(
            anti_alias_fir(
                fs, anti_alias_cutoff_hz(fs, slowest, config.samples_per_rev, config.min_speed_rpm)
            )
        )
        self._filtered = FilteredSamples(self._prefilter.delay)
        self._resamplers = [
            OrderResampler(fs, s, config.samples_per_rev, config.min_speed_rpm, self._filtered)
            for s in self.shafts
        ]
        self._averagers = [
            SynchronousAverager(config.samples_per_rev, config.tsa_mode, config.tsa_revs)
            for _ in self.shafts
        ]
        self._na4 = [ind.Na4() for _ in self.shafts]
        self._teeth = dict(zip(('input', 'idle', 'output'), config.teeth))
        self._pending_frames: list[tuple[int, FloatArray]] = []
        self.index = 0

    def add_samples(self, x: NDArray[np.floating]) -> None:
        """Append samples of this channel (the angle source must be fed for the same block)."""
        samples: FloatArray = np.asarray(x, dtype=np.float64)
        if not np.all(np.isfinite(samples)):
            raise SignalError(
                f'{int(np.count_nonzero(~np.isfinite(samples)))} samples are NaN or inf'
            )
        self._filtered.append(self._prefilter(samples), samples.size)
        self._buffer = np.concatenate([self._buffer, samples])
        frame = self.frame_length
        while self._buffer.size >= frame:
            self._pending_frames.append((self._buffer_start, self._buffer[:frame].copy()))
            self._buffer = self._buffer[frame:]
            self._buffer_start += frame
        self.index += samples.size

    def frames(self) -> list[FrameFeatures]:
        """Return the frames whose speed is known (or that can never get one)."""
        out = []
        while self._pending_frames:
            start, data = self._pending_frames[0]
            t0, t1 = start / self.fs, (start + data.size) / self.fs
            clock = self.angle.clock
            have_speed = clock.t.size >= 2 and clock.t[-1] >= t1
            if not have_speed and self.index / self.fs - t1 < 3.0:
                break  # wait for the pulses that cover this frame (up to 3 s)
            self._pending_frames.pop(0)
            out.append(
                self._frame_features(
                    start, data, self.angle.speed_rpm(t0, t1) if have_speed else math.nan
                )
            )
        return out

    def _frame_features(self, start: int, data: FloatArray, speed: float) -> FrameFeatures:
        c = self.config
        # One FFT per frame serves the mesh-harmonic level and the envelope.
        spectrum = np.fft.rfft(data)
        power = hann_power_from_rfft(spectrum, data.size)
        freqs = self._frame_freqs  # every frame has frame_length samples
        # Band levels (rms, rms1, rms2) are band_rms's: one owner per published value.
        values: dict[str, float] = {}
        try:
            values['kurtosis'], values['crest_factor'] = ind.kurtosis_and_crest_factor(data)
        except SignalError:
            pass  # a flat frame (dead sensor) has no shape: the sensor check reports it
        if math.isfinite(speed) and speed > 0:
            f_m = c.mesh_frequency_hz(speed)
            f_p = c.pump_frequency_hz(speed)
            values['rms0'] = mesh_harmonic_rms(
                freqs, power, f_m, (c.sidebands + 0.5) * f_p, min(c.mesh_high_hz, self.fs / 2)
            )
            amps = harmonic_amplitudes(data, self.fs, f_m, 3)
            values['mesh_h1'], values['mesh_h2'], values['mesh_h3'] = (float(a) for a in amps)
            if amps[0] > 0:
                values['hr2'], values['hr3'] = ind.harmonic_ratios(amps)
            ef, espec = band_envelope_spectrum(data, self.fs, c.envelope_band_hz, spectrum)
            # Chamber-locked bubble collapses: the f_p line of the high-band envelope (unit of
            # the channel) and its ratio to the envelope floor.
            values['envelope_pump_line'] = line_amplitude(ef, espec, f_p)
            values['envelope_pump_ratio'] = line_to_floor(ef, espec, f_p)
            # Repeating (impacts) versus random (bubble collapses) high-band content.
            band = band_signal(spectrum, data.size, self._hf_bins, self._band_oversampling)
            # Only angles up to the last knot inside the frame: with the knot after the frame
            # (there is one, or the frame would wait) the clock's answer there is final, so
            # the indicators never depend on how the stream was cut into blocks.
            clock = self.angle.clock
            last = int(np.searchsorted(clock.t, (start + data.size) / self.fs, 'right')) - 1
            final_theta = float(clock.theta[last]) if last >= 0 else -math.inf
            values.update(
                high_band_indicators(
                    band, self.fs * self._band_oversampling, start / self.fs, clock,
                    c.teeth[0] / c.teeth[2],
                    c.rotor_lobes, c.teeth[2], final_theta, self._chamber_window,
                )
            )  # fmt: skip
        return FrameFeatures(start, speed, values)

    def _tsa_features(
        self,
        shaft: str,
        teeth: int,
        tsa: FloatArray,
        n: int,
        end_theta: float,
        per_rev: float,
        na4: ind.Na4,
    ) -> TsaFeatures:
        clock = self.angle.clock
        end_time = float(clock.time_at(np.array([end_theta]))[0])
        start_theta = max(end_theta - n * per_rev, clock.valid_from)
        start_time = float(clock.time_at(np.array([start_theta]))[0])
        speed = (end_theta - start_theta) / max(end_time - start_time, 1e-12) * 60 / (2 * np.pi)
        sig = gear_signals(tsa, teeth, harmonics=3)
        values = {
            'mesh_h1': float(sig.mesh_amplitudes[0]),
            'mesh_h2': float(sig.mesh_amplitudes[1]),
            'mesh_h3': float(sig.mesh_amplitudes[2]),
            'rms': float(np.std(tsa)),
        }
        try:
            values['hr2'], values['hr3'] = ind.harmonic_ratios(sig.mesh_amplitudes)
            values['fm0'] = ind.fm0(tsa, sig.mesh_amplitudes)
            values['fm4'] = ind.fm4(sig.difference)
            values['residual_kurtosis'], values['residual_crest_factor'] = (
                ind.kurtosis_and_crest_factor(sig.residual)
            )
            values['na4'] = na4.update(sig.residual)
        except SignalError:
            pass  # a flat record (no vibration) has no shape indicators
        return TsaFeatures(shaft, n, speed, end_time, tsa, order_spectrum(tsa), values)

    def tsa_records(self) -> list[TsaFeatures]:
        """Return the TSA records completed so far (all shafts)."""
        out = []
        clock = self.angle.clock
        lowest = math.inf
        for shaft, resampler, averager, na4 in zip(
            self.shafts, self._resamplers, self._averagers, self._na4
        ):
            numbers, revs = resampler.revolutions(clock)
            if resampler.next_rev is not None:
                lowest = min(lowest, resampler.next_rev * 2 * np.pi / shaft.ratio)
            if not revs.shape[0]:
                continue
            teeth = self._teeth[shaft.name]
            per_rev = 2 * np.pi / shaft.ratio
            for number, rev in zip(numbers, revs):
                # One revolution at a time, so each record knows the revolution that ended it.
                for tsa, n in averager.add(rev[None, :]):
                    out.append(
                        self._tsa_features(
                            shaft.name, teeth, tsa, n, (number + 1) * per_rev, per_rev, na4
                        )
                    )
        keep = [r.keep_from for r in self._resamplers]
        if None not in keep:  # every shaft has consumed a revolution: trim what none needs
            self._filtered.drop_before(min(k for k in keep if k is not None))
        # Frames waiting for their speed, and the frame being filled, need the knots from
        # two before their start: the speed is measured over the whole frame, and the angle
        # at the frame's start needs the knot before the segment that holds it.
        first_needed = self._pending_frames[0][0] if self._pending_frames else self._buffer_start
        if clock.theta.size:
            k = int(np.searchsorted(clock.t, first_needed / self.fs)) - 2
            lowest = min(lowest, float(clock.theta[max(k, 0)]))
        if math.isfinite(lowest):
            self.angle.release(self, lowest)
        return out
