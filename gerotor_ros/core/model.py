"""Torsional model of the input gear -> idle gear -> output gear train with a gerotor load.

Five inertias in series (model_spec.md 2.3): motor J_m - input shaft (k_s1, c_s1) - input gear
J1 - mesh 1-2 - idler J2 - mesh 2-3 - output gear J3 - pump shaft (k_s3, c_s3) - rotor set J_p.
Meshes have time-varying stiffness evaluated at the actual gear angles, a backlash dead zone,
viscous damping (optionally gated by contact) and a static transmission error from the ISO
1328-1 grade. The drag torque fluctuates with the pump chamber phase.

State (always 10 values, SI): deviations q = theta - ratio * theta_ref(t) of the input gear,
idler, output gear, pump rotor and motor, then their rates. In the kinematic drive the motor
follows theta_ref exactly (q_m = 0); in the motor drive it obeys a slip-line torque law.

The fixed-step RK4 kernel is compiled with numba and carries its state explicitly, so a run
split into any number of calls gives bit-identical samples. :func:`reference_solution`
integrates the same right-hand side with ``scipy.integrate.solve_ivp`` (DOP853).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field

import numba
import numpy as np
from numpy.typing import NDArray

from gerotor_ros.core.errors import ParameterError
from gerotor_ros.core.gears import (
    Gear,
    Material,
    StiffnessCurve,
    fourier_series,
    iso1328_tolerances_um,
    mesh_geometry,
    pe_mesh_stiffness,
    rectangular_mesh_stiffness,
)
from gerotor_ros.core.model_params import ModelParams

FloatArray = NDArray[np.float64]
TABLE_POINTS = 4096
"""Points per cycle of the periodic stiffness, STE and drag tables (linear interpolation)."""

# Output columns of :meth:`Simulator.run` (one row per output sample).
OUTPUTS = (
    'dte12_m', 'dte23_m', 'kte12_m', 'kte23_m', 'a12_m_s2', 'a23_m_s2', 'w12_n', 'w23_n',
    'theta1_rad', 'theta2_rad', 'theta3_rad', 'thetap_rad', 'omega1_rad_s', 'omega2_rad_s',
    'omega3_rad_s', 'omegap_rad_s', 'contact12', 'contact23', 'impact12_m_s', 'impact23_m_s',
    'omegam_rad_s', 'thetam_rad', 'input_torque_nm', 'drag_torque_nm', 'alpha1_rad_s2',
    'alpha2_rad_s2', 'alpha3_rad_s2', 'alphap_rad_s2', 'a12_elastic_m_s2', 'a23_elastic_m_s2',
)  # fmt: skip
COL = {name: i for i, name in enumerate(OUTPUTS)}

# Layout of the packed parameter vector handed to the compiled kernel.
_P = (
    'rb1', 'rb2', 'rb3', 'J1', 'J2', 'J3', 'Jp', 'Jm', 'ks1', 'cs1', 'ks3', 'cs3', 'c12', 'c23',
    'b12', 'b23', 'z1', 'z2', 'zp', 'gamma', 'r2', 'r3', 'Td0', 'lam_amp', 'cav_on', 'cav_scale',
    'motor', 'cm', 'Tin0', 'gated', 'ecc1', 'ecc2', 'ecc3', 'beta1', 'beta2', 'beta3',
    'prof_w0', 'prof_w1', 'prof_ts', 'prof_dt', 'iJ1', 'iJ2', 'iJ3', 'iJp', 'iJm', 'am',
    'prof_n', 'prof_kdt',
)  # fmt: skip
# A tabulated speed profile follows the packed vector: prof_n speeds (rad/s) at
# t = k prof_kdt, then the reference angles there (rad).
# Indices into the packed vector, spelled out so numba freezes them as constants.
_rb1 = 0
_rb2 = 1
_rb3 = 2
_J1 = 3
_J2 = 4
_J3 = 5
_Jp = 6
_Jm = 7
_ks1 = 8
_cs1 = 9
_ks3 = 10
_cs3 = 11
_c12 = 12
_c23 = 13
_b12 = 14
_b23 = 15
_z1 = 16
_z2 = 17
_zp = 18
_gamma = 19
_r2 = 20
_r3 = 21
_Td0 = 22
_lam_amp = 23
_cav_on = 24
_cav_scale = 25
_motor = 26
_cm = 27
_Tin0 = 28
_gated = 29
_ecc1 = 30
_ecc2 = 31
_ecc3 = 32
_beta1 = 33
_beta2 = 34
_beta3 = 35
_prof_w0 = 36
_prof_w1 = 37
_prof_ts = 38
_prof_dt = 39
_iJ1 = 40
_iJ2 = 41
_iJ3 = 42
_iJp = 43
_iJm = 44
_am = 45
_prof_n = 46
_prof_kdt = 47
_PROF_TABLE = 48
# Rows of the table array (TABLE_ROWS).
_T_K12 = 0
_T_K23 = 1
_T_E12 = 2
_T_DE12 = 3
_T_E23 = 4
_T_DE23 = 5
_T_DRAG = 6
_T_DDE12 = 7
_T_DDE23 = 8
_T_AM = 9  # then dam, ddam of gear 1, the same of gear 2 and gear 3 (rows 9-17)
_TWO_PI = 2.0 * math.pi
RUNOUT_PHASES_RAD = (0.0, 1.1, 2.3)
"""Angular position of each gear's runout (input, idle, output), rad."""
_RPM = 60.0 / _TWO_PI


@dataclass(frozen=True)
class SpeedProfile:
    """Reference input speed: constant, a linear ramp between two speeds, or tabulated.

    Parameters
    ----------
    start_rpm : float
        Input speed before the ramp (rpm).
    end_rpm : float, optional
        Input speed after the ramp (rpm); ``None`` for a constant speed.
    ramp_start_s, ramp_duration_s : float
        When the ramp starts and how long it lasts (s).
    knots_rpm : tuple of float
        A measured profile instead: speeds at t = k ``knot_interval_s`` (rpm), linear in
        between, the last one held (see :meth:`tabulated`); empty for the analytic forms.
    knot_interval_s : float
        Spacing of ``knots_rpm`` (s).
    """

    start_rpm: float
    end_rpm: float | None = None
    ramp_start_s: float = 0.0
    ramp_duration_s: float = 0.0
    knots_rpm: tuple[float, ...] = ()
    knot_interval_s: float = 0.0

    @classmethod
    def tabulated(cls, times_s: FloatArray, rpm: FloatArray, interval_s: float) -> SpeedProfile:
        """Return a profile through measured (time, speed) points, resampled every interval.

        Times are from the start of the simulation; before the first point its speed holds.
        """
        times_s, rpm = np.asarray(times_s, dtype=float), np.asarray(rpm, dtype=float)
        if times_s.size < 2 or not interval_s > 0:
            raise ParameterError('a tabulated profile needs two points and a positive interval')
        grid = np.arange(0.0, float(times_s.max()) + interval_s, interval_s)
        knots = tuple(float(v) for v in np.interp(grid, times_s, rpm))
        return cls(knots[0], knots_rpm=knots, knot_interval_s=float(interval_s))

    def __post_init__(self) -> None:
        if self.knots_rpm:
            if len(self.knots_rpm) < 2 or not self.knot_interval_s > 0:
                raise ParameterError(
                    'a tabulated profile needs two speeds and a positive interval'
                )
            bad = [v for v in self.knots_rpm if not (math.isfinite(v) and 0 < v <= 20000)]
            if bad:
                raise ParameterError(f'input speed must be in (0, 20000] rpm, got {bad[0]!r}')
        for value in (self.start_rpm, self.end_rpm):
            if value is not None and not (math.isfinite(value) and 0 < value <= 20000):
                raise ParameterError(f'input speed must be in (0, 20000] rpm, got {value!r}')
        if self.end_rpm is not None and not self.ramp_duration_s > 0:
            raise ParameterError(
                f'a ramp needs a positive duration, got {self.ramp_duration_s!r} s'
            )
        if self.ramp_start_s < 0:
            raise ParameterError(f'ramp start must be >= 0 s, got {self.ramp_start_s!r}')

    def packed(self) -> tuple[float, float, float, float]:
        """Return (omega0, omega1, t_start, duration) for the kernel (rad/s, s)."""
        w0 = self.start_rpm / _RPM
        if self.end_rpm is None:
            return w0, w0, 1e300, 1.0
        return w0, self.end_rpm / _RPM, self.ramp_start_s, self.ramp_duration_s

    def table(self) -> FloatArray:
        """Return the tabulated profile for the kernel: speeds (rad/s), then angles (rad)."""
        if not self.knots_rpm:
            return np.zeros(0)
        w = np.asarray(self.knots_rpm) / _RPM
        angle = np.concatenate([[0.0], np.cumsum(0.5 * (w[1:] + w[:-1]) * self.knot_interval_s)])
        return np.concatenate([w, angle])

    def speed_rpm(self, t: FloatArray | float) -> FloatArray:
        """Return the reference input speed at times ``t`` (rpm)."""
        if self.knots_rpm:
            grid = np.arange(len(self.knots_rpm)) * self.knot_interval_s
            return np.asarray(np.interp(np.asarray(t, dtype=np.float64), grid, self.knots_rpm))
        w0, w1, ts, dt = self.packed()
        frac = np.clip((np.asarray(t, dtype=np.float64) - ts) / dt, 0.0, 1.0)
        return np.asarray((w0 + (w1 - w0) * frac) * _RPM)


@dataclass(frozen=True)
class GearTrain:
    """Derived quantities of the model: gears, inertias, mesh stiffness, STE, damping.

    Build with :func:`build_gear_train`; all values SI.
    """

    params: ModelParams
    gears: tuple[Gear, Gear, Gear]
    material: Material
    inertias: tuple[float, float, float]
    contact_ratios: tuple[float, float]
    stiffness_curves: tuple[StiffnessCurve, StiffnessCurve]
    mean_stiffness: tuple[float, float]
    mesh_damping: tuple[float, float]
    shaft_damping: tuple[float, float]
    ste_amplitudes_m: tuple[FloatArray, FloatArray]
    eccentricity_m: tuple[float, float, float]
    tables: dict[str, FloatArray] = field(repr=False)

    @property
    def base_radii(self) -> tuple[float, float, float]:
        """Return the base radii (m) of input, idler and output gear."""
        return tuple(g.base_radius_m for g in self.gears)  # type: ignore[return-value]

    @property
    def static_mesh_force_n(self) -> float:
        """Return the static mesh force W = T_d0 / r_b3 (N), equal on both meshes."""
        return self.params.drag_torque_nm / self.gears[2].base_radius_m

    def mesh_frequency_hz(self, input_speed_rpm: float) -> float:
        """Return the mesh frequency z1 n / 60 (Hz)."""
        return self.params.teeth_input * input_speed_rpm / 60.0

    def pump_frequency_hz(self, input_speed_rpm: float) -> float:
        """Return the chamber-passing frequency z_i n_pump / 60 (Hz)."""
        p = self.params
        return p.rotor_lobes * input_speed_rpm * p.teeth_input / p.teeth_output / 60.0


def _stiffness_table(curve: StiffnessCurve, params: ModelParams) -> FloatArray:
    tau = np.arange(TABLE_POINTS) / TABLE_POINTS
    if params.stiffness_model in ('table', 'rectangular'):
        # Periodic linear interpolation of the curve itself (no truncation).
        return np.interp(tau, curve.tau, curve.stiffness_n_m, period=1.0)
    series = fourier_series(curve, min(params.stiffness_harmonics, curve.tau.size // 2))
    return series.evaluate(tau, lanczos=params.lanczos_sigma)


def _modulation_tables(
    depth: float, width_teeth: float, teeth: int
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Return A(theta), dA/dtheta, d2A/dtheta2 of a gear's once-per-rev STE modulation.

    A = 1 + depth * w(theta): w = cos(theta) for ``width_teeth`` = 0, else a periodic
    Gaussian of that full width at half maximum (in teeth) centred at theta = 0, a local
    error zone such as a damaged or badly cut group of teeth (model_spec 3.5). Derivatives
    by FFT: exact for the sampled periodic table.
    """
    theta = _TWO_PI * np.arange(TABLE_POINTS) / TABLE_POINTS
    if width_teeth > 0:
        sigma = width_teeth * _TWO_PI / teeth / (2 * math.sqrt(2 * math.log(2)))
        dist = np.mod(theta + math.pi, _TWO_PI) - math.pi
        w = np.exp(-0.5 * (dist / sigma) ** 2)
    else:
        w = np.cos(theta)
    order = np.fft.rfftfreq(TABLE_POINTS, 1.0 / TABLE_POINTS)  # cycles per revolution
    spectrum = np.fft.rfft(w)
    dw = np.fft.irfft(1j * order * spectrum, TABLE_POINTS)
    ddw = np.fft.irfft(-(order**2) * spectrum, TABLE_POINTS)
    return 1.0 + depth * w, depth * dw, depth * ddw


@functools.lru_cache(maxsize=16)
def _pe_stiffness(driver: Gear, driven: Gear, material: Material, points: int) -> StiffnessCurve:
    """Return the PE mesh stiffness of a pair, computed once per geometry in a process.

    It is most of the cost of :func:`build_gear_train` (~0.9 s), and sweeps, critical-factor
    searches and the diagnosis grid rebuild the train many times with the same gears.
    """
    return pe_mesh_stiffness(driver, driven, material, points)


def build_gear_train(params: ModelParams, stiffness_points: int = 1024) -> GearTrain:
    """Derive gears, inertias, stiffness, damping and STE tables from ``params``.

    Raises
    ------
    ParameterError
        If the geometry is inconsistent (bore larger than root, contact ratio outside (1, 2)).
    """
    p = params
    material = Material(p.young_modulus_pa, p.poisson_ratio, p.density_kg_m3)
    common = dict(
        module_m=p.module_m, pressure_angle_rad=p.pressure_angle_rad, face_width_m=p.face_width_m
    )
    g1 = Gear(p.teeth_input, bore_m=p.bore_input_m, **common)
    g2 = Gear(p.teeth_idler, bore_m=p.bore_idler_m, **common)
    g3 = Gear(p.teeth_output, bore_m=p.bore_output_m, **common)
    inertias = (g1.inertia_kg_m2(material), g2.inertia_kg_m2(material), g3.inertia_kg_m2(material))
    pe = (
        _pe_stiffness(g1, g2, material, stiffness_points),
        _pe_stiffness(g2, g3, material, stiffness_points),
    )
    if p.stiffness_model == 'rectangular':
        # Same mean, single-pair and double-pair levels as the PE curve (model_spec 4.2).
        curves = tuple(
            rectangular_mesh_stiffness(
                float(np.min(c.stiffness_n_m)),
                float(np.min(c.stiffness_n_m))
                + (c.mean_n_m - float(np.min(c.stiffness_n_m))) / (c.contact_ratio - 1),
                c.contact_ratio,
                stiffness_points,
            )
            for c in pe
        )
    else:
        curves = pe
    k_tables = [_stiffness_table(c, p) for c in curves]
    k_mean = (float(np.mean(k_tables[0])), float(np.mean(k_tables[1])))
    if min(np.min(k_tables[0]), np.min(k_tables[1])) <= 0:
        raise ParameterError('the truncated stiffness series goes negative; use more harmonics')
    rb = (g1.base_radius_m, g2.base_radius_m, g3.base_radius_m)
    m = [inertias[i] / rb[i] ** 2 for i in range(3)]
    me12 = m[0] * m[1] / (m[0] + m[1])
    me23 = m[1] * m[2] / (m[1] + m[2])
    c12 = 2 * p.damping_ratio_mesh12 * math.sqrt(k_mean[0] * me12)
    c23 = 2 * p.damping_ratio_mesh23 * math.sqrt(k_mean[1] * me23)
    jm, j1, j3, jp = p.motor_inertia_kg_m2, inertias[0], inertias[2], p.pump_inertia_kg_m2
    cs1 = (
        2
        * p.damping_ratio_input_shaft
        * math.sqrt(p.input_drive_stiffness_nm_rad * jm * j1 / (jm + j1))
    )
    cs3 = (
        2
        * p.damping_ratio_pump_shaft
        * math.sqrt(p.pump_shaft_stiffness_nm_rad * j3 * jp / (j3 + jp))
    )

    # STE (model_spec 3.5): pair peak-to-peak from the tooth-to-tooth tolerances of both gears,
    # split over the mesh harmonics by ste_weights, sum of amplitudes = E_pp / 2.
    tol = [
        iso1328_tolerances_um(
            2e3 * g.pitch_radius_m, p.module_m * 1e3, p.face_width_m * 1e3, p.accuracy_grade
        )
        for g in (g1, g2, g3)
    ]
    weights = np.asarray(p.ste_weights, dtype=np.float64)
    total = float(weights.sum()) or 1.0
    ste = []
    for a, b in ((0, 1), (1, 2)):
        e_pp = p.ste_scale * math.hypot(tol[a]['f_i_prime'], tol[b]['f_i_prime']) * 1e-6
        ste.append(weights / total * e_pp / 2)
    ecc = tuple(
        p.eccentricity_scale * t['F_p'] / 2 * 1e-6 + runout * 1e-6
        for t, runout in zip(tol, p.runout_um)
    )

    phi = _TWO_PI * np.arange(TABLE_POINTS) / TABLE_POINTS
    tables = {'k12': k_tables[0], 'k23': k_tables[1]}
    for name, amps in (('12', ste[0]), ('23', ste[1])):
        n = np.arange(1, amps.size + 1)
        tables[f'e{name}'] = (amps * np.cos(np.outer(phi, n))).sum(axis=1)
        tables[f'de{name}'] = (-amps * n * np.sin(np.outer(phi, n))).sum(axis=1)
        tables[f'dde{name}'] = (-amps * n**2 * np.cos(np.outer(phi, n))).sum(axis=1)
    for i, (gear, depth) in enumerate(zip((g1, g2, g3), p.ste_modulation_depth), start=1):
        am, dam, ddam = _modulation_tables(depth, p.ste_modulation_width_teeth, gear.teeth)
        tables[f'am{i}'], tables[f'dam{i}'], tables[f'ddam{i}'] = am, dam, ddam
    if p.drag_waveform == 'sine':
        g = np.sin(phi)
    else:
        g = np.sum([np.sin(k * phi) / k for k in range(1, 6)], axis=0)
    tables['drag'] = g / np.max(np.abs(g))
    return GearTrain(
        params=p,
        gears=(g1, g2, g3),
        material=material,
        inertias=inertias,
        contact_ratios=(mesh_geometry(g1, g2).contact_ratio, mesh_geometry(g2, g3).contact_ratio),
        stiffness_curves=curves,  # type: ignore[arg-type]
        mean_stiffness=k_mean,
        mesh_damping=(c12, c23),
        shaft_damping=(cs1, cs3),
        ste_amplitudes_m=(ste[0], ste[1]),
        eccentricity_m=ecc,  # type: ignore[arg-type]
        tables=tables,
    )


def pack_parameters(train: GearTrain, profile: SpeedProfile) -> FloatArray:
    """Return the parameter vector of the compiled kernel (layout ``_P``)."""
    p = train.params
    rb1, rb2, rb3 = train.base_radii
    lam = (
        p.fluctuation_factor / 2 if p.lambda_definition == 'pp_over_mean' else p.fluctuation_factor
    )
    values = {
        'rb1': rb1, 'rb2': rb2, 'rb3': rb3,
        'J1': train.inertias[0], 'J2': train.inertias[1], 'J3': train.inertias[2],
        'Jp': p.pump_inertia_kg_m2, 'Jm': p.motor_inertia_kg_m2,
        'ks1': p.input_drive_stiffness_nm_rad, 'cs1': train.shaft_damping[0],
        'ks3': p.pump_shaft_stiffness_nm_rad, 'cs3': train.shaft_damping[1],
        'c12': train.mesh_damping[0], 'c23': train.mesh_damping[1],
        'b12': p.half_backlash_12_m, 'b23': p.half_backlash_23_m,
        'z1': p.teeth_input, 'z2': p.teeth_idler, 'zp': p.rotor_lobes,
        'gamma': p.mesh_phase_offset,
        'r2': p.teeth_input / p.teeth_idler, 'r3': p.teeth_input / p.teeth_output,
        'Td0': p.drag_torque_nm, 'lam_amp': lam,
        'cav_on': p.cavitation_onset_rpm, 'cav_scale': p.cavitation_scale_rpm,
        'motor': 1.0 if p.drive_mode == 'motor' else 0.0, 'cm': p.motor_slope_nm_s_rad,
        'Tin0': p.drag_torque_nm * p.teeth_input / p.teeth_output,
        'gated': 1.0 if p.gated_damping else 0.0,
        'ecc1': train.eccentricity_m[0], 'ecc2': train.eccentricity_m[1],
        'ecc3': train.eccentricity_m[2],
        'beta1': RUNOUT_PHASES_RAD[0], 'beta2': RUNOUT_PHASES_RAD[1],
        'beta3': RUNOUT_PHASES_RAD[2],
        'am': 1.0 if any(p.ste_modulation_depth) else 0.0,
    }  # fmt: skip
    w0, w1, ts, dt = profile.packed()
    values.update(prof_w0=w0, prof_w1=w1, prof_ts=ts, prof_dt=dt)
    values.update(prof_n=len(profile.knots_rpm), prof_kdt=profile.knot_interval_s)
    for name in ('J1', 'J2', 'J3', 'Jp', 'Jm'):
        values[f'i{name}'] = 1.0 / values[name]
    return np.concatenate([[float(values[name]) for name in _P], profile.table()])


_MASK = TABLE_POINTS - 1
_TABLE_SCALE = TABLE_POINTS / _TWO_PI


@numba.njit(cache=True, error_model='numpy', inline='always')
def _index(phase: float) -> tuple[int, int, float]:
    """Return the two table indices around ``phase`` (rad) and the interpolation weight."""
    x = phase * _TABLE_SCALE
    fl = math.floor(x)
    i = int(fl) & _MASK  # TABLE_POINTS is a power of two: the mask is a cheap modulo
    return i, (i + 1) & _MASK, x - fl


@numba.njit(cache=True, error_model='numpy', inline='always')
def _interp(tables: FloatArray, row: int, i: int, j: int, frac: float) -> float:
    # One 2-D array instead of a tuple of arrays: taking arrays out of a tuple costs
    # reference-count updates on every call, which tripled the cost of the RHS.
    return float(tables[row, i] + frac * (tables[row, j] - tables[row, i]))


@numba.njit(cache=True, error_model='numpy', inline='always')
def _reference(t: float, P: FloatArray) -> tuple[float, float, float]:
    """Return theta_ref, omega_ref, alpha_ref of the input shaft at time t."""
    n = int(P[_prof_n])
    if n > 0:
        # Tabulated: speed linear between knots (constant acceleration), last speed held.
        kdt = P[_prof_kdt]
        k = min(int(t / kdt), n - 1)
        tau = t - k * kdt
        w_a = P[_PROF_TABLE + k]
        theta_a = P[_PROF_TABLE + n + k]
        if k == n - 1:
            return theta_a + w_a * tau, w_a, 0.0
        acc_k = (P[_PROF_TABLE + k + 1] - w_a) / kdt
        return theta_a + w_a * tau + 0.5 * acc_k * tau * tau, w_a + acc_k * tau, acc_k
    w0 = P[_prof_w0]
    w1 = P[_prof_w1]
    ts = P[_prof_ts]
    dt = P[_prof_dt]
    if t <= ts:
        return w0 * t, w0, 0.0
    tau = t - ts
    if tau < dt:
        acc = (w1 - w0) / dt
        return w0 * t + 0.5 * acc * tau * tau, w0 + acc * tau, acc
    return w0 * ts + 0.5 * (w0 + w1) * dt + w1 * (tau - dt), w1, 0.0


@numba.njit(cache=True, error_model='numpy', inline='always')
def _dead_zone(d: float, b: float) -> float:
    if d > b:
        return d - b
    if d < -b:
        return d + b
    return 0.0


@numba.njit(cache=True, error_model='numpy', inline='always')
def _rhs(
    t: float, y: FloatArray, P: FloatArray, T: FloatArray, dy: FloatArray, aux: FloatArray
) -> None:
    """Write dy/dt into ``dy`` and the mesh quantities into ``aux`` (length 12)."""
    th_ref, w_ref, a_ref = _reference(t, P)
    q1, q2, q3, qp, qm = y[0], y[1], y[2], y[3], y[4]
    v1, v2, v3, vp, vm = y[5], y[6], y[7], y[8], y[9]
    r2 = P[_r2]
    r3 = P[_r3]
    th1 = th_ref + q1
    th2 = r2 * th_ref + q2
    th3 = r3 * th_ref + q3
    thp = r3 * th_ref + qp
    w1 = w_ref + v1
    w2 = r2 * w_ref + v2
    w3 = r3 * w_ref + v3
    phi12 = P[_z1] * th1
    phi23 = P[_z2] * th2 + _TWO_PI * P[_gamma]
    i12, j12, f12 = _index(phi12)
    i23, j23, f23 = _index(phi23)
    e12 = _interp(T, _T_E12, i12, j12, f12)
    de12 = _interp(T, _T_DE12, i12, j12, f12) * P[_z1] * w1
    e23 = _interp(T, _T_E23, i23, j23, f23)
    de23 = _interp(T, _T_DE23, i23, j23, f23) * P[_z2] * w2
    if P[_am] != 0.0:
        # Once-per-rev modulation of the tooth-to-tooth error by each gear of the mesh.
        ia, ja, fa = _index(th1)
        ib, jb, fb = _index(th2)
        ic, jc, fc = _index(th3)
        a1 = _interp(T, _T_AM, ia, ja, fa)
        da1 = _interp(T, _T_AM + 1, ia, ja, fa) * w1
        a2 = _interp(T, _T_AM + 3, ib, jb, fb)
        da2 = _interp(T, _T_AM + 4, ib, jb, fb) * w2
        a3 = _interp(T, _T_AM + 6, ic, jc, fc)
        da3 = _interp(T, _T_AM + 7, ic, jc, fc) * w3
        de12 = a1 * a2 * de12 + (da1 * a2 + a1 * da2) * e12
        e12 = a1 * a2 * e12
        de23 = a2 * a3 * de23 + (da2 * a3 + a2 * da3) * e23
        e23 = a2 * a3 * e23
    if P[_ecc1] != 0.0 or P[_ecc2] != 0.0 or P[_ecc3] != 0.0:
        s1 = math.sin(th1 + P[_beta1])
        s2 = math.sin(th2 + P[_beta2])
        s3 = math.sin(th3 + P[_beta3])
        e12 += P[_ecc1] * s1 + P[_ecc2] * s2
        e23 += P[_ecc2] * s2 + P[_ecc3] * s3
        c1 = math.cos(th1 + P[_beta1]) * w1
        c2 = math.cos(th2 + P[_beta2]) * w2
        c3 = math.cos(th3 + P[_beta3]) * w3
        de12 += P[_ecc1] * c1 + P[_ecc2] * c2
        de23 += P[_ecc2] * c2 + P[_ecc3] * c3
    rb1 = P[_rb1]
    rb2 = P[_rb2]
    rb3 = P[_rb3]
    d12 = rb1 * q1 - rb2 * q2 - e12
    d23 = rb2 * q2 - rb3 * q3 - e23
    dd12 = rb1 * v1 - rb2 * v2 - de12
    dd23 = rb2 * v2 - rb3 * v3 - de23
    b12 = P[_b12]
    b23 = P[_b23]
    x12 = _dead_zone(d12, b12)
    x23 = _dead_zone(d23, b23)
    g12 = 1.0
    g23 = 1.0
    if P[_gated] != 0.0:
        g12 = 0.5 * (1.0 + math.tanh((abs(d12) - b12) / 1e-8))
        g23 = 0.5 * (1.0 + math.tanh((abs(d23) - b23) / 1e-8))
    k12 = _interp(T, _T_K12, i12, j12, f12)
    k23 = _interp(T, _T_K23, i23, j23, f23)
    w12f = k12 * x12 + P[_c12] * dd12 * g12
    w23f = k23 * x23 + P[_c23] * dd23 * g23
    # Drag torque with the chamber-locked fluctuation; lambda may grow above a cavitation onset.
    lam = P[_lam_amp]
    if P[_cav_on] > 0.0:
        n_rpm = w_ref * (60.0 / _TWO_PI)
        if n_rpm > P[_cav_on]:
            lam = lam * math.exp((n_rpm - P[_cav_on]) / P[_cav_scale])
    ip, jp, fp = _index(P[_zp] * thp)
    td = P[_Td0] * (1.0 + lam * _interp(T, _T_DRAG, ip, jp, fp))
    ts1 = P[_ks1] * (qm - q1) + P[_cs1] * (vm - v1)
    ts3 = P[_ks3] * (q3 - qp) + P[_cs3] * (v3 - vp)
    # Multiplying by stored inverse inertias: divisions sit on the critical path.
    acc1 = (ts1 - rb1 * w12f) * P[_iJ1]
    acc2 = (rb2 * (w12f - w23f)) * P[_iJ2]
    acc3 = (rb3 * w23f - ts3) * P[_iJ3]
    accp = (ts3 - td) * P[_iJp]
    if P[_motor] != 0.0:
        accm = (P[_Tin0] - P[_cm] * vm - ts1) * P[_iJm]
    else:
        accm = a_ref
    dy[0] = v1
    dy[1] = v2
    dy[2] = v3
    dy[3] = vp
    dy[4] = vm if P[_motor] != 0.0 else 0.0
    dy[5] = acc1 - a_ref
    dy[6] = acc2 - r2 * a_ref
    dy[7] = acc3 - r3 * a_ref
    dy[8] = accp - r3 * a_ref
    dy[9] = accm - a_ref if P[_motor] != 0.0 else 0.0
    aux[0] = d12
    aux[1] = d23
    aux[2] = dd12
    aux[3] = dd23
    aux[4] = w12f
    aux[5] = w23f
    aux[6] = ts1
    aux[7] = td
    aux[8] = acc1
    aux[9] = acc2
    aux[10] = acc3
    aux[11] = accp


@numba.njit(cache=True, error_model='numpy', inline='always')
def _contact(d: float, b: float) -> float:
    if d > b:
        return 1.0
    if d < -b:
        return -1.0
    return 0.0


@numba.njit(cache=True, error_model='numpy', inline='always')
def _impact_velocity(
    side: float, b: float, d_old: float, d_new: float, v_old: float, v_new: float
) -> float:
    """Return the mesh velocity where |delta| crossed b inside a step (linear interpolation).

    Signed by the flank hit (``side``): interpolation can flip a grazing (~0) velocity.
    """
    span = abs(d_new) - abs(d_old)
    frac = (b - abs(d_old)) / span if span > 0.0 else 1.0
    return side * abs(v_old + frac * (v_new - v_old))


@numba.njit(cache=True, error_model='numpy', inline='always')
def _error_acceleration(
    P: FloatArray, T: FloatArray, mesh: int, th: FloatArray, w: FloatArray, al: FloatArray
) -> float:
    """Return the second time derivative of the STE of mesh 0 (1-2) or 1 (2-3) (m/s^2).

    ``th``, ``w``, ``al``: angle, speed and acceleration of the three gears. The tooth-to-tooth
    part s(phi) times the modulation A = A_a(theta_a) A_b(theta_b), plus the runouts.
    """
    a = mesh
    b = mesh + 1
    if mesh == 0:
        phi = P[_z1] * th[0]
        dphi = P[_z1] * w[0]
        ddphi = P[_z1] * al[0]
    else:
        phi = P[_z2] * th[1] + _TWO_PI * P[_gamma]
        dphi = P[_z2] * w[1]
        ddphi = P[_z2] * al[1]
    i, j, f = _index(phi)
    row = _T_E12 if mesh == 0 else _T_E23
    drow = _T_DE12 if mesh == 0 else _T_DE23
    ddrow = _T_DDE12 if mesh == 0 else _T_DDE23
    s0 = _interp(T, row, i, j, f)
    s1 = _interp(T, drow, i, j, f) * dphi
    s2 = _interp(T, ddrow, i, j, f) * dphi * dphi + _interp(T, drow, i, j, f) * ddphi
    if P[_am] != 0.0:
        ia, ja, fa = _index(th[a])
        ib, jb, fb = _index(th[b])
        aa = _interp(T, _T_AM + 3 * a, ia, ja, fa)
        daa = _interp(T, _T_AM + 3 * a + 1, ia, ja, fa)
        ddaa = _interp(T, _T_AM + 3 * a + 2, ia, ja, fa)
        ab = _interp(T, _T_AM + 3 * b, ib, jb, fb)
        dab = _interp(T, _T_AM + 3 * b + 1, ib, jb, fb)
        ddab = _interp(T, _T_AM + 3 * b + 2, ib, jb, fb)
        amp = aa * ab
        damp = daa * w[a] * ab + aa * dab * w[b]
        ddamp = (
            (ddaa * w[a] * w[a] + daa * al[a]) * ab
            + 2.0 * daa * w[a] * dab * w[b]
            + aa * (ddab * w[b] * w[b] + dab * al[b])
        )
        total = ddamp * s0 + 2.0 * damp * s1 + amp * s2
    else:
        total = s2
    for g in (a, b):
        ecc = P[_ecc1 + g]
        if ecc != 0.0:
            ang = th[g] + P[_beta1 + g]
            total += ecc * (math.cos(ang) * al[g] - math.sin(ang) * w[g] * w[g])
    return float(total)


@numba.njit(cache=True, error_model='numpy')
def _run_kernel(
    y: FloatArray,
    start_index: int,
    n_samples: int,
    n_sub: int,
    fs: float,
    P: FloatArray,
    T: FloatArray,
    out: FloatArray,
) -> None:
    """Advance ``y`` by ``n_samples`` output samples with ``n_sub`` RK4 steps each."""
    h = 1.0 / (fs * n_sub)
    k1 = np.empty(10)
    k2 = np.empty(10)
    k3 = np.empty(10)
    k4 = np.empty(10)
    yt = np.empty(10)
    aux = np.empty(12)
    gear_th = np.empty(3)
    gear_w = np.empty(3)
    gear_al = np.empty(3)
    r2 = P[_r2]
    r3 = P[_r3]
    b12 = P[_b12]
    b23 = P[_b23]
    # Same time expression as inside the loop, so a chunk boundary changes no bit.
    _rhs((start_index * n_sub) * h, y, P, T, k1, aux)
    s12 = _contact(aux[0], b12)
    s23 = _contact(aux[1], b23)
    d12_old = aux[0]
    d23_old = aux[1]
    dd12_old = aux[2]
    dd23_old = aux[3]
    for i in range(n_samples):
        imp12 = 0.0
        imp23 = 0.0
        for sub in range(n_sub):
            step = (start_index + i) * n_sub + sub
            t = step * h
            for j in range(10):
                yt[j] = y[j] + 0.5 * h * k1[j]
            _rhs(t + 0.5 * h, yt, P, T, k2, aux)
            for j in range(10):
                yt[j] = y[j] + 0.5 * h * k2[j]
            _rhs(t + 0.5 * h, yt, P, T, k3, aux)
            for j in range(10):
                yt[j] = y[j] + h * k3[j]
            _rhs(t + h, yt, P, T, k4, aux)
            for j in range(10):
                y[j] += h / 6.0 * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j])
            # The derivative at the end of this step is k1 of the next one (evaluated once).
            _rhs((step + 1) * h, y, P, T, k1, aux)
            # Impacts: a mesh leaving free flight (|delta| crossing b); velocity interpolated
            # linearly to the crossing.
            n12 = _contact(aux[0], b12)
            n23 = _contact(aux[1], b23)
            if s12 == 0.0 and n12 != 0.0:
                imp12 = _impact_velocity(n12, b12, d12_old, aux[0], dd12_old, aux[2])
            if s23 == 0.0 and n23 != 0.0:
                imp23 = _impact_velocity(n23, b23, d23_old, aux[1], dd23_old, aux[3])
            s12 = n12
            s23 = n23
            d12_old = aux[0]
            d23_old = aux[1]
            dd12_old = aux[2]
            dd23_old = aux[3]
        # Outputs at the sample instant, accelerations from the equations of motion.
        t_out = (start_index + i + 1) / fs
        th_ref, w_ref, a_ref = _reference(t_out, P)
        rb1 = P[_rb1]
        rb2 = P[_rb2]
        rb3 = P[_rb3]
        row = out[i]
        row[0] = aux[0]
        row[1] = aux[1]
        row[2] = rb1 * y[0] - rb2 * y[1]
        row[3] = rb2 * y[1] - rb3 * y[2]
        row[4] = rb1 * aux[8] - rb2 * aux[9]
        row[5] = rb2 * aux[9] - rb3 * aux[10]
        row[6] = aux[4]
        row[7] = aux[5]
        row[8] = th_ref + y[0]
        row[9] = r2 * th_ref + y[1]
        row[10] = r3 * th_ref + y[2]
        row[11] = r3 * th_ref + y[3]
        row[12] = w_ref + y[5]
        row[13] = r2 * w_ref + y[6]
        row[14] = r3 * w_ref + y[7]
        row[15] = r3 * w_ref + y[8]
        row[16] = s12
        row[17] = s23
        row[18] = imp12
        row[19] = imp23
        row[20] = w_ref + y[9]
        row[21] = th_ref + y[4]
        row[22] = aux[6]
        row[23] = aux[7]
        row[24] = aux[8]
        row[25] = aux[9]
        row[26] = aux[10]
        row[27] = aux[11]
        # Elastic part of the LOA accelerations: without the second derivative of the STE.
        for g in range(3):
            gear_th[g] = row[8 + g]
            gear_w[g] = row[12 + g]
            gear_al[g] = aux[8 + g]
        row[28] = row[4] - _error_acceleration(P, T, 0, gear_th, gear_w, gear_al)
        row[29] = row[5] - _error_acceleration(P, T, 1, gear_th, gear_w, gear_al)


TABLE_ROWS = (
    'k12', 'k23', 'e12', 'de12', 'e23', 'de23', 'drag', 'dde12', 'dde23',
    'am1', 'dam1', 'ddam1', 'am2', 'dam2', 'ddam2', 'am3', 'dam3', 'ddam3',
)  # fmt: skip
"""Rows of the kernel's table array, in the order ``_rhs`` reads them."""


def _tables(train: GearTrain) -> FloatArray:
    return np.ascontiguousarray(np.stack([train.tables[k] for k in TABLE_ROWS]), dtype=np.float64)


def static_equilibrium(train: GearTrain) -> FloatArray:
    """Return the state of static equilibrium at t = 0 (model_spec 3.6).

    Both meshes carry W = T_d0 / r_b3 in drive-side contact (delta = b + W/k_mean + e(0)),
    the shafts are twisted by their torques, all rates follow the reference speed.
    """
    p = train.params
    rb1, rb2, rb3 = train.base_radii
    w = train.static_mesh_force_n
    t_in = w * rb1
    tab = train.tables
    i23 = int(round(p.mesh_phase_offset * TABLE_POINTS)) % TABLE_POINTS
    ecc = [e * math.sin(b) for e, b in zip(train.eccentricity_m, RUNOUT_PHASES_RAD)]
    e12 = float(tab['e12'][0] * tab['am1'][0] * tab['am2'][0]) + ecc[0] + ecc[1]
    e23 = float(tab['e23'][i23] * tab['am2'][0] * tab['am3'][0]) + ecc[1] + ecc[2]
    d12 = p.half_backlash_12_m + w / train.mean_stiffness[0] + e12
    d23 = p.half_backlash_23_m + w / train.mean_stiffness[1] + e23
    y = np.zeros(10)
    qm = 0.0
    y[0] = qm - t_in / p.input_drive_stiffness_nm_rad
    y[1] = (rb1 * y[0] - d12) / rb2
    y[2] = (rb2 * y[1] - d23) / rb3
    y[3] = y[2] - p.drag_torque_nm / p.pump_shaft_stiffness_nm_rad
    y[4] = qm
    return y


@dataclass
class SimulationResult:
    """Output samples of a run: ``data[:, COL[name]]`` with ``t`` the sample times (s)."""

    t: FloatArray
    data: FloatArray

    def __getitem__(self, name: str) -> FloatArray:
        return np.asarray(self.data[:, COL[name]])


class Simulator:
    """Streaming fixed-step simulator of the gear train.

    Parameters
    ----------
    params : ModelParams
        Model parameters.
    profile : SpeedProfile
        Reference input speed.
    sample_rate_hz : float
        Output sample rate (Hz); the integration step is 1 / (substeps * sample_rate_hz).
    substeps : int
        RK4 steps per output sample (4 recommended at 51.2 kHz, model_spec 5.3).
    train : GearTrain, optional
        Prebuilt derived quantities (saves the stiffness computation in sweeps).

    Notes
    -----
    ``state`` and ``sample_index`` are the whole streaming state: :meth:`run` called with
    n = a + b samples gives the same rows as a call with a followed by one with b.
    """

    def __init__(
        self,
        params: ModelParams,
        profile: SpeedProfile,
        sample_rate_hz: float = 51200.0,
        substeps: int = 4,
        train: GearTrain | None = None,
    ) -> None:
        if not sample_rate_hz > 0 or not math.isfinite(sample_rate_hz):
            raise ParameterError(f'sample rate must be positive, got {sample_rate_hz!r} Hz')
        if not isinstance(substeps, int) or not 1 <= substeps <= 64:
            raise ParameterError(f'substeps must be an integer in [1, 64], got {substeps!r}')
        self.params = params
        self.profile = profile
        self.sample_rate_hz = float(sample_rate_hz)
        self.substeps = substeps
        self.train = train if train is not None else build_gear_train(params)
        self.packed = pack_parameters(self.train, profile)
        self.tables = _tables(self.train)
        self.state = static_equilibrium(self.train)
        self.sample_index = 0

    def run(self, n_samples: int) -> SimulationResult:
        """Advance by ``n_samples`` output samples and return them."""
        if n_samples < 0:
            raise ParameterError(f'n_samples must be >= 0, got {n_samples}')
        out = np.empty((n_samples, len(OUTPUTS)))
        _run_kernel(
            self.state, self.sample_index, n_samples, self.substeps, self.sample_rate_hz,
            self.packed, self.tables, out,
        )  # fmt: skip
        t = (self.sample_index + 1 + np.arange(n_samples)) / self.sample_rate_hz
        self.sample_index += n_samples
        if not np.all(np.isfinite(out)):
            raise ParameterError(
                'the simulation diverged (non-finite state); check the parameters'
            )
        return SimulationResult(t, out)


@numba.njit(cache=True, error_model='numpy')
def _rhs_array(t: float, y: FloatArray, P: FloatArray, T: FloatArray) -> FloatArray:
    dy = np.empty(10)
    aux = np.empty(12)
    _rhs(t, y, P, T, dy, aux)
    return dy


@numba.njit(cache=True, error_model='numpy')
def _aux_array(t: float, y: FloatArray, P: FloatArray, T: FloatArray) -> FloatArray:
    dy = np.empty(10)
    aux = np.empty(12)
    _rhs(t, y, P, T, dy, aux)
    return aux


def reference_solution(
    sim: Simulator, n_samples: int, rtol: float = 1e-10, atol: float = 1e-13
) -> SimulationResult:
    """Integrate the same model with ``solve_ivp`` (DOP853) from the simulator's state.

    Returns the columns ``dte12_m``, ``dte23_m``, ``a12_m_s2``, ``a23_m_s2``, ``w12_n``,
    ``w23_n`` (others are NaN) at the simulator's output instants; the simulator is not advanced.
    """
    from scipy.integrate import solve_ivp

    fs = sim.sample_rate_hz
    t0 = sim.sample_index / fs
    t_eval = (sim.sample_index + 1 + np.arange(n_samples)) / fs
    P, T = sim.packed, sim.tables
    sol = solve_ivp(
        lambda t, y: _rhs_array(t, y, P, T),
        (t0, t_eval[-1]),
        sim.state.copy(),
        method='DOP853',
        t_eval=t_eval,
        rtol=rtol,
        atol=atol,
    )
    if not sol.success:
        raise ParameterError(f'solve_ivp failed: {sol.message}')
    out = np.full((n_samples, len(OUTPUTS)), np.nan)
    rb1, rb2, rb3 = sim.train.base_radii
    for i in range(n_samples):
        aux = _aux_array(t_eval[i], sol.y[:, i], P, T)
        out[i, COL['dte12_m']] = aux[0]
        out[i, COL['dte23_m']] = aux[1]
        out[i, COL['w12_n']] = aux[4]
        out[i, COL['w23_n']] = aux[5]
        out[i, COL['a12_m_s2']] = rb1 * aux[8] - rb2 * aux[9]
        out[i, COL['a23_m_s2']] = rb2 * aux[9] - rb3 * aux[10]
    return SimulationResult(t_eval, out)
