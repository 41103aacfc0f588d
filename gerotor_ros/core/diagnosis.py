"""Diagnosis against the dynamic model: a recording's fluctuation factor and its margin to rattle.

The study's threshold (above a critical drag-torque fluctuation factor lambda the idle gear
set loses contact and impacts) becomes a number for one recording in three steps:

1. **Features that no unknown gain touches**, per speed bin of the recording, from the
   order-domain (angle-synchronous) Fourier coefficients of one-second windows:

   - the input shaft's torsional ripple at the chamber order o_c = lobes z1 / z3 and its
     second harmonic, from the input-shaft encoder (rad: the encoder is its own
     calibration). The drag-torque ripple winds up the input drive (coupling and shaft),
     so this ripple grows with lambda and, while the teeth stay in contact, does not
     depend on the gear error;
   - ratios of the vibration channel's order amplitudes: chamber order over mesh order
     (z1), the chamber sidebands of the mesh order over the mesh order, second mesh
     harmonic over the first. A housing transfer gain cancels; the gear error does not,
     which is how the fit sees it.

2. **A model grid**: the same recorder fed by the simulated rig (model and sensor chain,
   without cavitation bursts) at the bin's speed for lambda on :data:`LAMBDA_GRID` and the
   tooth-error scale ``ste_scale`` (rho_a) on :data:`STE_GRID`; the unknowns of the
   recording (lambda, ste_scale, a speed-dependent lambda) are replaced, everything else
   is the user's model of the rig. Points run in parallel processes and are cached per
   speed.

3. **A fit**: chi-square over the features (measured standard errors plus a model-error
   allowance per feature), profiled over ste_scale; the interval is where the profile is
   within a 90 % threshold of its minimum (scaled up by the reduced chi-square when the
   model does not fit to within the allowances). The critical factors come from
   :func:`~gerotor_ros.core.critical.critical_fluctuation_factors` at the fitted ste_scale,
   and the margin is critical minus estimate.
"""

from __future__ import annotations

import hashlib
import math
import os
import pickle
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gerotor_ros.core.critical import critical_fluctuation_factors
from gerotor_ros.core.errors import GerotorError
from gerotor_ros.core.model import SpeedProfile
from gerotor_ros.core.model_params import ModelParams
from gerotor_ros.core.rig import SimulatedRig
from gerotor_ros.core.sensors import DAQ_RATES_HZ, SensorParams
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


class DiagnosisError(GerotorError):
    """The recording cannot be diagnosed; the message says what is missing."""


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


# ---------------------------------------------------------------------------- model grid


@dataclass(frozen=True)
class GridSetup:
    """What the model grid must imitate of the recording (see :func:`grid_setup`)."""

    params: dict[str, Any]
    speed_rpm: float
    channel: str
    sample_rate_hz: float
    encoder_lines: int
    encoder_step: int
    seconds: float = MODEL_SECONDS


MODEL_UNKNOWNS = {'fluctuation_factor': 0.0, 'ste_scale': 1.0, 'cavitation_onset_rpm': 0.0}
"""Model parameters a recording cannot tell (set per grid point or switched off)."""


def unknowns_removed(params: ModelParams) -> ModelParams:
    """Return the user's model with what the diagnosis estimates reset (never read)."""
    return params.replace(**MODEL_UNKNOWNS)


def grid_setup(recorder: FeatureRecorder, params: ModelParams, speed_rpm: float) -> GridSetup:
    """Return the model-grid settings that imitate ``recorder``'s stream at one speed."""
    info = recorder.info
    if info is None or recorder.channel is None:
        raise DiagnosisError('no stream description or vibration channel')
    fs = info.sample_rate_hz
    rate = fs if fs in DAQ_RATES_HZ else 51200.0
    channel = recorder.channel
    if channel not in ('accel_x', 'accel_y', 'accel_z', 'mic'):
        channel = 'mic' if channel.startswith('mic') else 'accel_x'
    count = recorder.encoder_resolution_rad()
    lines = min(1 << 20, max(1, round(2 * np.pi / count / 4))) if count else 1024
    interval = recorder.encoder_interval_s()
    step = max(1, round(interval * rate)) if interval else round(rate / 500.0)
    return GridSetup(
        unknowns_removed(params).as_dict(), round(float(speed_rpm), 1), channel, rate,
        int(lines), int(step),
    )  # fmt: skip


def record_rig(
    rig: SimulatedRig, seconds: float, settle_s: float, encoder_step: int
) -> tuple[FeatureRecorder, dict[str, float]]:
    """Feed ``seconds`` of a simulated rig to a new :class:`FeatureRecorder`, as a bag would.

    The first ``settle_s`` are dropped; an encoder reading (the rig's quantised input-shaft
    angle) every ``encoder_step`` samples (none for 0), stamped on the DAQ clock as the
    sim_rig node stamps it. Also returns the model's contact-loss and back-side-contact fractions.
    """
    info = rig.stream_info()
    recorder = FeatureRecorder(info.channel_names[0] if len(info.channel_names) == 1 else None)
    recorder.add_info(info)
    fs, block = info.sample_rate_hz, rig.block_size
    settle = int(round(settle_s * fs / block))
    total = settle + max(1, int(round(seconds * fs / block)))
    loss = back = kept = 0
    for k in range(total):
        index = rig.next_index
        out = rig.next_block()
        if k < settle:
            continue
        stamp = round(index * 1e9 / fs)
        recorder.add_block(stamp, info.channel_names, out.samples.astype(np.float32))
        if encoder_step > 0:
            for j in range(-index % encoder_step, block, encoder_step):
                t_ns = stamp + round(j * 1e9 / fs)
                recorder.add_encoder(t_ns, float(out.truth['encoder_rad'][j]))
        c12, c23 = out.truth['contact12'], out.truth['contact23']
        loss += int(np.count_nonzero((c12 == 0) | (c23 == 0)))
        back += int(np.count_nonzero((c12 < 0) | (c23 < 0)))
        kept += c12.size
    contact = {
        'contact_loss_ratio': loss / max(kept, 1),
        'back_contact_ratio': back / max(kept, 1),
    }
    return recorder, contact


def model_point(setup: GridSetup, fluctuation: float, ste_scale: float) -> dict[str, Any]:
    """Run the simulated rig at one grid point through a :class:`FeatureRecorder`.

    Returns the speed bin (its coefficients), the contact-loss and back-side-contact
    fractions of the analysed time.
    """
    params = ModelParams.from_mapping(
        setup.params, fluctuation_factor=fluctuation, ste_scale=ste_scale
    )
    sensors = SensorParams(sample_rate_hz=setup.sample_rate_hz, encoder_lines=setup.encoder_lines)
    block = 2048
    rig = SimulatedRig(params, sensors, SpeedProfile(setup.speed_rpm), [setup.channel], block, 0)
    recorder, contact = record_rig(rig, setup.seconds, MODEL_SETTLE_S, setup.encoder_step)
    bins = recorder.bins(Orders.of(params), min_windows=1)
    if not bins:
        raise DiagnosisError('the model run gave no speed bin (too short?)')
    b = max(bins, key=lambda b: b.windows)
    return {
        'fluctuation_factor': fluctuation,
        'ste_scale': ste_scale,
        'bin': b,
        **contact,
    }


def _point_task(task: tuple[GridSetup, float, float]) -> dict[str, Any]:
    return model_point(*task)


_GRID_CACHE: dict[tuple[Any, ...], list[dict[str, Any]]] = {}


def _cache_key(setup: GridSetup) -> tuple[Any, ...]:
    return (repr(sorted(setup.params.items())), setup.speed_rpm, setup.channel,
            setup.sample_rate_hz, setup.encoder_lines, setup.encoder_step, setup.seconds,
            LAMBDA_GRID, STE_GRID)  # fmt: skip


def model_grid(
    setup: GridSetup, jobs: int = 1, progress: Callable[[int, int], None] | None = None
) -> list[dict[str, Any]]:
    """Return the model points of the (lambda, ste_scale) grid at one speed (cached)."""
    key = _cache_key(setup)
    if key in _GRID_CACHE:
        return _GRID_CACHE[key]
    stored = _stored_grid(key)
    if stored is not None:
        _GRID_CACHE[key] = stored
        return stored
    tasks = [(setup, lam, s) for s in STE_GRID for lam in LAMBDA_GRID]
    points: list[dict[str, Any]] = []
    if jobs <= 1:
        for task in tasks:
            points.append(_point_task(task))
            if progress:
                progress(len(points), len(tasks))
    else:
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor

        context = multiprocessing.get_context('spawn')
        with ProcessPoolExecutor(jobs, mp_context=context) as pool:
            for point in pool.map(_point_task, tasks, chunksize=4):
                points.append(point)
                if progress:
                    progress(len(points), len(tasks))
    _GRID_CACHE[key] = points
    _store_grid(key, points)
    return points


CACHE_ENV = 'GEROTOR_CACHE_DIR'
"""Directory of the model-grid cache (default ``~/.cache/gerotor_ros``; empty = no cache)."""

_CODE = ('model.py', 'model_params.py', 'gears.py', 'sensors.py', 'rig.py', 'diagnosis.py')
"""Sources whose change invalidates stored grids."""


def _grid_file(key: tuple[Any, ...]) -> Path | None:
    root = os.environ.get(CACHE_ENV, str(Path.home() / '.cache' / 'gerotor_ros'))
    if not root:
        return None
    digest = hashlib.sha1(repr(key).encode())
    here = Path(__file__).parent
    for name in _CODE:
        digest.update((here / name).read_bytes())
    return Path(root) / f'diagnosis_grid_{digest.hexdigest()[:20]}.pkl'


def _stored_grid(key: tuple[Any, ...]) -> list[dict[str, Any]] | None:
    """Return a grid stored by an earlier run with the same setup and code, if any."""
    path = _grid_file(key)
    if path is None or not path.is_file():
        return None
    try:
        with path.open('rb') as f:
            points = pickle.load(f)
    except (OSError, pickle.UnpicklingError, EOFError, AttributeError, TypeError):
        return None  # a damaged or foreign file: run the grid again
    return points if isinstance(points, list) else None


def _store_grid(key: tuple[Any, ...], points: list[dict[str, Any]]) -> None:
    """Store a grid for later runs; a cache that cannot be written is only a slower rerun."""
    path = _grid_file(key)
    if path is None:
        return
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        part = path.with_suffix(f'.{os.getpid()}.tmp')
        with part.open('wb') as f:
            pickle.dump(points, f)
        part.replace(path)  # atomic: a reader never sees half a file
    except OSError:
        pass


# ---------------------------------------------------------------------------------- fit


FINE_LAMBDA = np.round(np.arange(0.0, LAMBDA_GRID[-1] + 1e-9, 0.02), 6)
"""Fluctuation factors the chi-square is evaluated at (between grid points: linear)."""

FINE_STE_PER_STEP = 4
"""Points per ste_scale grid step (linear in log ste_scale)."""


@dataclass
class Fit:
    """The fitted fluctuation factor of one speed bin (see :func:`fit_bin`)."""

    estimate: float
    low: float
    high: float
    ste_scale: float
    ste_low: float
    ste_high: float
    chi2_min: float
    dof: int
    features: dict[str, dict[str, float]]
    profile: tuple[FloatArray, FloatArray]
    curves: dict[str, dict[float, FloatArray]]


def _fine_ste() -> FloatArray:
    logs = np.log(np.asarray(STE_GRID))
    out = [logs[0]]
    for a, b in zip(logs, logs[1:]):
        out.extend(a + (b - a) * np.arange(1, FINE_STE_PER_STEP + 1) / FINE_STE_PER_STEP)
    return np.asarray(np.exp(np.asarray(out)), dtype=np.float64)


def _refine(coarse: FloatArray, fine_s: FloatArray) -> FloatArray:
    """Interpolate a (ste, lambda) grid array onto (fine_s, FINE_LAMBDA).

    Linear in lambda on each coarse ste row, then linear in log ste between the rows.
    """
    rows = np.array([np.interp(FINE_LAMBDA, LAMBDA_GRID, row) for row in coarse])
    log_grid = np.log(np.asarray(STE_GRID))
    out = np.empty((fine_s.size, FINE_LAMBDA.size))
    for j in range(FINE_LAMBDA.size):
        out[:, j] = np.interp(np.log(fine_s), log_grid, rows[:, j])
    return out


def fit_bin(measured: SpeedBin, points: list[dict[str, Any]]) -> Fit:
    """Fit lambda (and ste_scale) of one bin to the model grid; profile chi-square interval.

    Raises
    ------
    DiagnosisError
        If the bin has no usable feature.
    """
    values, errors, floors = feature_values(measured)
    names = sorted(values)
    if not names:
        raise DiagnosisError('no feature could be measured in this speed bin')
    lam_grid = np.asarray(LAMBDA_GRID)
    ste_grid = np.asarray(STE_GRID)
    # model[f][i_ste, i_lambda] on the coarse grid
    model = {f: np.full((ste_grid.size, lam_grid.size), np.nan) for f in names}
    model_err = {f: np.zeros((ste_grid.size, lam_grid.size)) for f in names}
    by_point = {(p['ste_scale'], p['fluctuation_factor']): p for p in points}
    for i, s in enumerate(STE_GRID):
        for j, lam in enumerate(LAMBDA_GRID):
            v, e, _ = feature_values(by_point[(s, lam)]['bin'], floors)
            for f in names:
                model[f][i, j] = v.get(f, np.nan)
                model_err[f][i, j] = e.get(f, 0.0)
    names = [f for f in names if np.all(np.isfinite(model[f]))]
    if not names:
        raise DiagnosisError('the model grid gives none of the measured features')
    fine_s = _fine_ste()
    chi2 = np.zeros((fine_s.size, FINE_LAMBDA.size))
    fine_model: dict[str, FloatArray] = {}
    for f in names:
        fine = _refine(model[f], fine_s)
        fine_model[f] = fine
        # The model's own scatter (chaotic rattle does not average out in a few seconds).
        sigma2 = errors[f] ** 2 + _refine(model_err[f], fine_s) ** 2 + MODEL_ERROR[f] ** 2
        chi2 += (values[f] - fine) ** 2 / sigma2
    profile = chi2.min(axis=0)
    best = np.unravel_index(int(np.argmin(chi2)), chi2.shape)
    chi2_min = float(chi2[best])
    dof = max(1, len(names) - 2)
    threshold = chi2_min + INTERVAL_CHI2 * max(1.0, chi2_min / dof)
    inside = FINE_LAMBDA[profile <= threshold]
    ste_inside = fine_s[chi2.min(axis=1) <= threshold]
    s_best = float(fine_s[best[0]])
    features = {}
    for f in names:
        fitted = float(fine_model[f][best])
        features[f] = {
            'measured': values[f],
            'model': fitted,
            'error': errors[f],
            'allowance': MODEL_ERROR[f],
            'residual': (values[f] - fitted) / math.sqrt(errors[f] ** 2 + MODEL_ERROR[f] ** 2),
        }
    curves = {f: {float(s): model[f][i] for i, s in enumerate(STE_GRID)} for f in names}
    return Fit(
        float(FINE_LAMBDA[best[1]]), float(inside.min()), float(inside.max()), s_best,
        float(ste_inside.min()), float(ste_inside.max()), chi2_min, dof, features,
        (FINE_LAMBDA.copy(), profile), curves,
    )  # fmt: skip


# ---------------------------------------------------------------------------- diagnosis


def _regime(estimate: float, contact_loss: float | None, back_side: float | None) -> str:
    if back_side is not None and estimate >= back_side:
        return 'double_sided'
    if contact_loss is not None and estimate >= contact_loss:
        return 'single_sided'
    return 'none'


def diagnose_bin(
    recorder: FeatureRecorder,
    measured: SpeedBin,
    params: ModelParams,
    jobs: int = 1,
    progress: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """Return the JSON-ready diagnosis of one speed bin (see :func:`diagnose`)."""
    setup = grid_setup(recorder, params, measured.speed_rpm)
    if progress:
        progress(f'model grid at {setup.speed_rpm:.0f} rpm '
                 f'({len(LAMBDA_GRID) * len(STE_GRID)} points)')  # fmt: skip
    points = model_grid(setup, jobs)
    fit = fit_bin(measured, points)
    model = ModelParams.from_mapping(setup.params, ste_scale=fit.ste_scale)
    critical = critical_fluctuation_factors(model, setup.speed_rpm)
    loss, back = critical.contact_loss, critical.back_side
    # More tooth error brings contact loss earlier: the margin's low end takes the largest
    # ste_scale the fit allows (one more search when the data leave ste_scale open).
    loss_worst = loss
    if fit.ste_high > 1.05 * fit.ste_scale and loss is not None:
        worst = ModelParams.from_mapping(setup.params, ste_scale=fit.ste_high)
        found = critical_fluctuation_factors(worst, setup.speed_rpm).contact_loss
        loss_worst = loss if found is None else min(loss, found)

    def margin(x: float, critical: float | None = loss) -> float | None:
        return None if critical is None else float(critical - x)

    return {
        'speed_rpm': measured.speed_rpm,
        'windows': measured.windows,
        'start_s': measured.start_s,
        'end_s': measured.end_s,
        'fluctuation_factor': {'estimate': fit.estimate, 'low': fit.low, 'high': fit.high},
        'ste_scale': fit.ste_scale,
        'ste_scale_interval': [fit.ste_low, fit.ste_high],
        'critical_fluctuation_factor': {
            'contact_loss': loss,
            'back_side': back,
            'contact_loss_at_ste_high': loss_worst,
        },
        'margin': {
            'estimate': margin(fit.estimate),
            'low': margin(fit.high, loss_worst),
            'high': margin(fit.low),
        },
        'impact_regime_predicted': _regime(fit.estimate, loss, back),
        'fit': {
            'features': fit.features,
            'residual': fit.chi2_min,
            'dof': fit.dof,
            'profile': {
                'fluctuation_factor': fit.profile[0][::5].tolist(),
                'chi2': fit.profile[1][::5].tolist(),
            },
            'grid': {
                'fluctuation_factor': list(LAMBDA_GRID),
                'ste_scale': list(STE_GRID),
                'curves': {
                    f: {str(s): c.tolist() for s, c in v.items()} for f, v in fit.curves.items()
                },  # fmt: skip
                'contact_loss_ratio': {
                    str(s): [p['contact_loss_ratio'] for p in points if p['ste_scale'] == s]
                    for s in STE_GRID
                },
            },
        },
    }


def diagnose(
    recorder: FeatureRecorder,
    params: ModelParams,
    jobs: int = 1,
    progress: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """Diagnose a recorded stream against the model: report.json's ``diagnosis``.

    Parameters
    ----------
    recorder : FeatureRecorder
        Fed with the whole recording.
    params : ModelParams
        The user's model of the rig (the recording's unknowns, :data:`MODEL_UNKNOWNS`,
        are replaced before use).
    jobs : int
        Processes running the model grid.
    progress : callable, optional
        Called with a line of text before each speed bin's model grid runs.

    Returns
    -------
    dict
        The bin with the smallest margin to contact loss at the top level
        (``fluctuation_factor``, ``critical_fluctuation_factor``, ``margin``,
        ``impact_regime_predicted``, ``speed_rpm``, ``fit``) and every bin in ``bins``.

    Raises
    ------
    DiagnosisError
        If the recording has no vibration channel, no shaft angle or too little data.
    """
    orders = Orders.of(params)
    bins = recorder.bins(orders)
    if not bins:
        raise DiagnosisError(
            f'no speed held for {MIN_WINDOWS} windows of {WINDOW_S:g} s: nothing to diagnose'
        )
    results = [diagnose_bin(recorder, b, params, jobs, progress) for b in bins]

    def worst(r: dict[str, Any]) -> float:
        m = r['margin']['estimate']
        return math.inf if m is None else float(m)

    best = min(results, key=worst)
    top: dict[str, Any] = {**best}
    top['bins'] = results
    top['channel'] = recorder.channel
    top['angle_source'] = 'encoder' if recorder.has_encoder else 'tach'
    used = set(top['fit']['features'])
    notes = []
    if not any(f.startswith('encoder_') for f in used):
        interval = recorder.encoder_interval_s()
        if interval:
            chamber_hz = Orders.of(params).chamber * top['speed_rpm'] / 60.0
            notes.append(
                f'encoder readings every {interval * 1e3:.1f} ms cannot resolve the chamber '
                f'order ({chamber_hz:.0f} Hz aliases near 0 Hz or their Nyquist frequency): '
                'lambda from vibration ratios only'
            )
        else:
            notes.append('no input-shaft encoder readings: lambda from vibration ratios only')
    if not any(f.startswith('vibration_') for f in used):
        notes.append(
            f'no vibration ratio used (channel {recorder.channel} dead, or its orders above '
            f'{VIBRATION_MAX_HZ:g} Hz): the tooth-error scale is barely observed, so the '
            "margin's low end uses the largest one the fit allows"
        )
    top['notes'] = notes
    top['model_parameters'] = {k: v for k, v in unknowns_removed(params).as_dict().items()
                               if k not in MODEL_UNKNOWNS}  # fmt: skip
    return top
