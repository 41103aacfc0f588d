"""Features of a recording that no unknown gain touches, per speed bin (diagnosis step 1).

Order-domain Fourier coefficients of one-second windows: the input shaft's torsional ripple
at the chamber order from the encoder, and ratios of a vibration channel's order amplitudes.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gerotor_ros.core.errors import DiagnosisError
from gerotor_ros.core.model.params import ModelParams
from gerotor_ros.core.stream import StreamInfo

FloatArray = NDArray[np.float64]


WINDOW_S = 1.0
"""Length of the windows whose order coefficients are averaged (s)."""

MIN_WINDOWS = 3
"""Windows a speed bin needs to be diagnosed."""

BIN_WIDTH = 0.05
"""Relative width of a speed bin (windows within 5 % of each other share a model grid)."""

MAX_BINS = 3
"""Speed bins diagnosed at most (the ones with the most windows)."""

LAMBDA_GRID = (0.0, 0.25, 0.5, 0.75, 1.0, 1.25, 1.5, 1.75, 2.0, 2.25, 2.5, 2.75, 3.0,
               3.5, 4.0, 4.5, 5.0, 5.5, 6.0)  # fmt: skip
"""Fluctuation factors the model is run at (peak-to-peak / mean); linear in between."""

STE_GRID = (0.25, 0.5, 1.0, 2.0, 3.0)
"""Tooth-error scales (actual / ISO tolerance) the model is run at; linear in log between."""

MODEL_SETTLE_S = 0.5
"""Simulated start-up discarded from every model point (s)."""

MODEL_SECONDS = 2.0
"""Simulated seconds per model point analysed (s)."""

MODEL_ERROR = {
    'encoder_chamber_1': 0.08,
    'encoder_chamber_2': 0.5,
    'vibration_chamber_over_mesh': 0.4,
    'vibration_sidebands_over_mesh': 0.4,
    'vibration_mesh2_over_mesh': 0.4,
}
"""Allowance for what the model cannot know, per feature (natural-log units: 0.08 = 8 %).

The encoder ripple is set by the drive stiffness and the drag torque, both in the model;
the vibration ratios also depend on the housing's transfer shape, which the model only
approximates.
"""

INTERVAL_CHI2 = 2.71
"""Profile chi-square rise that bounds the interval (90 % for one parameter)."""

VIBRATION_MAX_HZ = 1600.0
"""Highest frequency a vibration ratio may use (Hz). Below the first structural mode of a
compact pump housing (several kHz) the housing moves as a rigid mass, so a ratio of two
orders there does not depend on its transfer function; nearer the modes it would."""

VIBRATION_PREFERENCE = ('accel_x', 'accel_y', 'accel_z')
"""Vibration channels the diagnosis uses, in order of preference (else the first m/s^2
channel, else ``mic``)."""


@dataclass(frozen=True)
class Orders:
    """Orders of the input shaft the features look at (from the gear train)."""

    chamber: float
    mesh: float

    @classmethod
    def of(cls, params: ModelParams) -> Orders:
        """Return the chamber order lobes z1/z3 and the mesh order z1 of a model."""
        return cls(params.rotor_lobes * params.teeth_input / params.teeth_output,
                   float(params.teeth_input))  # fmt: skip

    def vibration(self) -> dict[str, float]:
        """Return the vibration orders by role."""
        c, m = self.chamber, self.mesh
        return {'chamber': c, 'mesh': m, 'lower': m - c, 'upper': m + c, 'mesh2': 2 * m}


@dataclass
class SpeedBin:
    """Averaged order coefficients of the windows of one speed bin.

    ``encoder`` and ``vibration`` map a role to (complex mean coefficient, standard error of
    the mean); amplitudes in rad (encoder) and in the channel's unit (vibration).
    """

    speed_rpm: float
    windows: int
    start_s: float
    end_s: float
    orders: Orders
    encoder: dict[str, tuple[complex, float]] = field(default_factory=dict)
    vibration: dict[str, tuple[complex, float]] = field(default_factory=dict)


def _hann(n: int) -> FloatArray:
    return np.asarray(0.5 - 0.5 * np.cos(2 * np.pi * (np.arange(n) + 0.5) / n))


def _coefficient(x: FloatArray, theta: FloatArray, order: float, weight: FloatArray) -> complex:
    """Return the amplitude-scaled Fourier coefficient of ``x`` at an order of ``theta``."""
    return complex(2.0 * np.sum(weight * x * np.exp(-1j * order * theta)) / np.sum(weight))


def _mean_and_error(values: list[complex]) -> tuple[complex, float]:
    z = np.asarray(values)
    mean = complex(z.mean())
    if z.size < 2:
        return mean, 0.0
    return mean, float(np.sqrt(np.sum(np.abs(z - mean) ** 2) / (z.size - 1) / z.size))


class FeatureRecorder:
    """Collect a stream's input-shaft encoder readings and one vibration channel.

    Fed like the monitors' pipeline (``add_info``, ``add_block``, ``add_encoder``) by the
    replay of a bag and by the model grid alike, so both sides go through one computation.
    Without encoder readings the angle comes from the tach channel (once per revolution;
    no encoder features then).

    Parameters
    ----------
    channel : str, optional
        Vibration channel to use (default: see :data:`VIBRATION_PREFERENCE`).
    """

    def __init__(self, channel: str | None = None) -> None:
        self.requested = channel
        self.channel: str | None = None
        self.info: StreamInfo | None = None
        self._blocks: list[tuple[int, FloatArray]] = []
        self._tach: list[tuple[int, FloatArray]] = []
        self._enc_t: list[int] = []
        self._enc_theta: list[float] = []

    def add_info(self, info: StreamInfo) -> None:
        """Use the first stream description; later ones must keep the channel."""
        if self.info is None:
            self.info = info
            self.channel = self._pick(info)

    def _pick(self, info: StreamInfo) -> str | None:
        names = info.channel_names
        if self.requested is not None:
            return self.requested if self.requested in names else None
        for name in VIBRATION_PREFERENCE:
            if name in names:
                return name
        for ch in info.channels:
            if ch.unit.replace(' ', '') in ('m/s^2', 'm/s2', 'm/s**2'):
                return ch.name
        return 'mic' if 'mic' in names else None

    def add_block(self, stamp_ns: int, names: Sequence[str], data: NDArray[np.floating]) -> None:
        """Keep the vibration and tach columns of one block (blocks with NaN are left out)."""
        if self.channel is None or self.channel not in names:
            return
        column = np.asarray(data[:, list(names).index(self.channel)], dtype=np.float64)
        if np.all(np.isfinite(column)):
            self._blocks.append((int(stamp_ns), column))
        if 'tach' in names:
            self._tach.append((int(stamp_ns), np.asarray(data[:, list(names).index('tach')])))

    def add_encoder(self, stamp_ns: int, theta_rad: float) -> None:
        """Keep one input-shaft encoder reading (rad)."""
        if math.isfinite(theta_rad):
            self._enc_t.append(int(stamp_ns))
            self._enc_theta.append(float(theta_rad))

    @property
    def has_encoder(self) -> bool:
        """Return whether enough encoder readings arrived to use them."""
        return len(self._enc_t) >= 100

    def encoder_resolution_rad(self) -> float | None:
        """Return the encoder's count (rad), or None without readings.

        Readings are whole counts, so the steps between readings differ by whole counts
        too: the smallest change of the step (second difference) is one count.
        """
        if not self.has_encoder:
            return None
        changes = np.abs(np.diff(self._encoder_angle(), 2))
        changes = changes[changes > 1e-9]
        return float(changes.min()) if changes.size else None

    def _encoder_angle(self) -> FloatArray:
        """Return the readings as a continuous angle (rad).

        Counters give a cumulative angle, used as it is (across a gap, too); a joint state
        wrapped to one turn is unwrapped, which needs under half a turn between readings.
        """
        theta = np.asarray(self._enc_theta)
        if np.ptp(theta) <= 2 * np.pi + 1e-6:
            return np.asarray(np.unwrap(theta))
        return theta

    def encoder_interval_s(self) -> float | None:
        """Return the median interval between encoder readings (s), or None."""
        if not self.has_encoder:
            return None
        return float(np.median(np.diff(np.asarray(self._enc_t)))) * 1e-9

    def _samples(self) -> tuple[FloatArray, FloatArray]:
        """Return the vibration samples and their times (s from the first block)."""
        if self.info is None or not self._blocks:
            raise DiagnosisError('no vibration channel (accel or mic) to diagnose')
        fs = self.info.sample_rate_hz
        t0 = self._blocks[0][0]
        times = [(s - t0) * 1e-9 + np.arange(x.size) / fs for s, x in self._blocks]
        return np.concatenate(times), np.concatenate([x for _, x in self._blocks])

    def _tach_angle(self, t0_ns: int) -> tuple[FloatArray, FloatArray]:
        """Return (times, angles) at the tach's rising edges (one pulse per revolution)."""
        if not self._tach or self.info is None:
            raise DiagnosisError('neither encoder readings nor a tach channel: no shaft angle')
        fs = self.info.sample_rate_hz
        pulses = int(self.info.extra.get('tach_pulses_per_rev', 1) or 1)
        x = np.concatenate([v for _, v in self._tach])
        t = np.concatenate([(s - t0_ns) * 1e-9 + np.arange(v.size) / fs for s, v in self._tach])
        level = 0.5 * (np.nanmax(x) + np.nanmin(x))
        edges = np.flatnonzero((x[:-1] < level) & (x[1:] >= level))
        if edges.size < 4:
            raise DiagnosisError(f'the tach has {edges.size} pulses: no shaft angle')
        # The crossing instant by linear interpolation between the two samples.
        frac = (level - x[edges]) / (x[edges + 1] - x[edges])
        times = t[edges] + frac / fs
        # Across a gap in the data, count the pulses it must have hidden (at the typical
        # spacing), so the angle after it stays whole turns right.
        spacing = np.diff(times)
        typical = float(np.median(spacing))
        steps = np.where(spacing > 1.5 * typical, np.round(spacing / typical), 1.0)
        count = np.concatenate([[0.0], np.cumsum(steps)])
        return times, 2 * np.pi * count / pulses

    def bins(self, orders: Orders, min_windows: int = MIN_WINDOWS) -> list[SpeedBin]:
        """Return the speed bins with their averaged order coefficients.

        Raises
        ------
        DiagnosisError
            Without a vibration channel, a shaft angle or enough data for one bin.
        """
        t, x = self._samples()
        t0_ns = self._blocks[0][0]
        if self.has_encoder:
            et = (np.asarray(self._enc_t) - t0_ns) * 1e-9
            etheta = self._encoder_angle()
        else:
            et, etheta = self._tach_angle(t0_ns)
        order = np.argsort(et, kind='stable')
        et, etheta = et[order], etheta[order]
        inside = (t >= et[0]) & (t <= et[-1])
        t, x = t[inside], x[inside]
        if t.size == 0:
            raise DiagnosisError('the shaft angle does not cover the vibration samples')
        theta = np.interp(t, et, etheta)
        windows = self._windows(t, x, theta, et, etheta, orders)
        return _group(windows, orders, min_windows)

    def _windows(
        self,
        t: FloatArray,
        x: FloatArray,
        theta: FloatArray,
        et: FloatArray,
        etheta: FloatArray,
        orders: Orders,
    ) -> list[dict[str, Any]]:
        out = []
        vib_orders = orders.vibration()
        edges = np.arange(t[0], t[-1] - 0.5 * WINDOW_S + 1e-9, WINDOW_S)
        for start in edges:
            stop = start + WINDOW_S
            sel = slice(*np.searchsorted(t, [start, stop]))
            esel = slice(*np.searchsorted(et, [start, stop]))
            n_enc = esel.stop - esel.start
            if sel.stop - sel.start < 64 or n_enc < 4:
                continue
            tw, thw = et[esel], etheta[esel]
            span = float(tw[-1] - tw[0])
            if span <= 0:
                continue
            # Quadratic in time: the speed and a ramp; what is left is the torsional ripple.
            u = (tw - tw.mean()) / span
            fit = np.polyfit(u, thw, 2) if n_enc >= 8 else np.polyfit(u, thw, 1)
            rpm = float(np.polyval(np.polyder(fit), 0.0)) / span * 60 / (2 * np.pi)
            if not rpm > 0:
                continue
            window: dict[str, Any] = {'t': float(start), 'rpm': rpm, 'enc': {}, 'vib': {}}
            if self.has_encoder and n_enc >= 16:
                ripple = thw - np.polyval(fit, u)
                w = _hann(n_enc)
                rate = (n_enc - 1) / span
                for k in (1, 2):
                    if _resolvable(k * orders.chamber * rpm / 60.0, rate):
                        window['enc'][f'chamber_{k}'] = _coefficient(
                            ripple, thw, k * orders.chamber, w
                        )
            xs, ths = x[sel], theta[sel]
            # A dead channel (constant output) has no orders: its ratios would be 0 / 0.
            if np.ptp(xs) > 0:
                w = _hann(xs.size)
                xs = xs - np.average(xs, weights=w)
                for role, o in vib_orders.items():
                    window['vib'][role] = _coefficient(xs, ths, o, w)
            out.append(window)
        return out


def _resolvable(f_hz: float, rate_hz: float) -> bool:
    """Return whether readings at ``rate_hz`` see a tone at ``f_hz`` well enough.

    Above the readings' Nyquist frequency the angle-domain projection still finds the tone
    (it is sampled at known angles), unless it aliases near 0 Hz, where the detrend takes
    it, or near rate/2, where its sampled amplitude depends on its phase.
    """
    alias = abs(f_hz - rate_hz * round(f_hz / rate_hz))
    return 0.05 * rate_hz <= alias <= 0.45 * rate_hz


def _group(windows: list[dict[str, Any]], orders: Orders, min_windows: int) -> list[SpeedBin]:
    """Group windows into speed bins of relative width :data:`BIN_WIDTH`."""
    groups: dict[int, list[dict[str, Any]]] = {}
    for w in windows:
        groups.setdefault(round(math.log(w['rpm']) / math.log1p(BIN_WIDTH)), []).append(w)
    out = []
    for members in groups.values():
        if len(members) < min_windows:
            continue
        b = SpeedBin(
            float(np.median([w['rpm'] for w in members])),
            len(members),
            min(w['t'] for w in members),
            max(w['t'] for w in members) + WINDOW_S,
            orders,
        )
        for side, target in (('enc', b.encoder), ('vib', b.vibration)):
            # A role some windows lack (a channel dead for a while) averages the others.
            for role in sorted({r for w in members for r in w[side]}):
                target[role] = _mean_and_error([w[side][role] for w in members if role in w[side]])
        out.append(b)
    out.sort(key=lambda b: -b.windows)
    return sorted(out[:MAX_BINS], key=lambda b: b.speed_rpm)


def feature_values(
    b: SpeedBin, floors: dict[str, float] | None = None
) -> tuple[dict[str, float], dict[str, float], dict[str, float]]:
    """Return the gain-free features of a bin (natural logs), their errors and the floors.

    ``floors`` (amplitude added before taking logs, one per coefficient: the measured
    standard errors) are computed from the bin when not given; the model grid is evaluated
    with the recording's floors so both sides bottom out alike.
    """
    if floors is None:
        floors = {}
        for side, coeffs in (('enc', b.encoder), ('vib', b.vibration)):
            for role, (_, err) in coeffs.items():
                floors[f'{side}.{role}'] = max(err, 1e-300)
    values: dict[str, float] = {}
    errors: dict[str, float] = {}

    def amp(side: str, role: str) -> tuple[float, float]:
        coeffs = b.encoder if side == 'enc' else b.vibration
        z, err = coeffs[role]
        fl = floors.get(f'{side}.{role}', 0.0)
        return abs(z) + fl, err

    for k in (1, 2):
        role = f'chamber_{k}'
        if role in b.encoder and f'enc.{role}' in floors:
            a, err = amp('enc', role)
            values[f'encoder_{role}'] = math.log(a)
            errors[f'encoder_{role}'] = err / a
    if b.vibration and all(f'vib.{r}' in floors for r in b.vibration):
        mesh, mesh_err = amp('vib', 'mesh')
        rel_mesh = mesh_err / mesh
        top_order = b.orders.vibration()
        for name, roles in (
            ('vibration_chamber_over_mesh', ('chamber',)),
            ('vibration_sidebands_over_mesh', ('lower', 'upper')),
            ('vibration_mesh2_over_mesh', ('mesh2',)),
        ):
            highest = max(top_order[r] for r in (*roles, 'mesh')) * b.speed_rpm / 60.0
            if highest > VIBRATION_MAX_HZ:
                continue
            parts = [amp('vib', r) for r in roles]
            top = sum(p[0] for p in parts)
            top_err = math.sqrt(sum(p[1] ** 2 for p in parts))
            values[name] = math.log(top / mesh)
            errors[name] = math.hypot(top_err / top, rel_mesh)
    return values, errors, floors
