"""The gear train's derived quantities: gears, inertias, mesh stiffness and STE tables, damping."""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from gerotor_ros.core.errors import ParameterError
from gerotor_ros.core.model.gears import (
    Gear,
    Material,
    StiffnessCurve,
    fourier_series,
    iso1328_tolerances_um,
    mesh_geometry,
    pe_mesh_stiffness,
    rectangular_mesh_stiffness,
)
from gerotor_ros.core.model.kernel import TABLE_POINTS
from gerotor_ros.core.model.params import ModelParams

FloatArray = NDArray[np.float64]
_TWO_PI = 2.0 * math.pi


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
    error zone such as a damaged or badly cut group of teeth (docs/model.md). Derivatives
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
        # Same mean, single-pair and double-pair levels as the PE curve (docs/model.md).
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

    # STE (docs/model.md): pair peak-to-peak from the tooth-to-tooth tolerances of both gears,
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
