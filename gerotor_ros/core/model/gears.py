"""Spur gear geometry, mesh stiffness (potential-energy method) and ISO 1328-1 tolerances.

Sources (docs/model.md, "Parameter set"): involute geometry of standard full-depth
spur gears; tooth compliances as a variable-section cantilever (Yang & Lin 1987, Tian 2004,
Chen & Shao 2011 root segment below the base circle); fillet-foundation compliance of Sainsot,
Velex & Duverger (2004); Hertz contact of Yang & Sun (1985); ISO 1328-1:1995 tolerances.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.integrate import trapezoid  # np.trapezoid needs numpy 2; this works with 1.x too

from gerotor_ros.core.errors import ParameterError

FloatArray = NDArray[np.float64]


def involute(alpha: float | FloatArray) -> float | FloatArray:
    """Return inv(alpha) = tan(alpha) - alpha (alpha in rad)."""
    return np.tan(alpha) - alpha


@dataclass(frozen=True)
class Material:
    """Isotropic gear material: Young's modulus ``e_pa`` (Pa), Poisson ratio, density (kg/m^3)."""

    e_pa: float = 206e9
    poisson: float = 0.3
    density_kg_m3: float = 7850.0


@dataclass(frozen=True)
class Gear:
    """A standard full-depth involute spur gear (rack-generated, profile shift ``x``).

    Parameters
    ----------
    teeth : int
        Number of teeth.
    module_m : float
        Module (m).
    pressure_angle_rad : float
        Standard pressure angle alpha0 (rad).
    face_width_m : float
        Face width (m).
    bore_m : float
        Bore diameter (m), for the fillet-foundation term and the inertia.
    addendum_coef, dedendum_clearance_coef, cutter_tip_radius_coef, profile_shift : float
        h_a*, c*, rho_f*, x (dimensionless).
    """

    teeth: int
    module_m: float = 2e-3
    pressure_angle_rad: float = math.radians(20.0)
    face_width_m: float = 12e-3
    bore_m: float = 20e-3
    addendum_coef: float = 1.0
    dedendum_clearance_coef: float = 0.25
    cutter_tip_radius_coef: float = 0.38
    profile_shift: float = 0.0

    def __post_init__(self) -> None:
        if not isinstance(self.teeth, int) or self.teeth < 6:
            raise ParameterError(
                f'a gear needs an integer number of teeth >= 6, got {self.teeth!r}'
            )
        for name in ('module_m', 'face_width_m', 'bore_m'):
            value = getattr(self, name)
            if not value > 0:
                raise ParameterError(f'gear {name} must be positive, got {value!r}')
        if not 0 < self.pressure_angle_rad < math.radians(35):
            raise ParameterError(
                'pressure angle must be in (0, 35) deg, '
                f'got {math.degrees(self.pressure_angle_rad)} deg'
            )
        if self.bore_m >= 2 * self.root_radius_m:
            raise ParameterError(
                f'bore {self.bore_m * 1e3:g} mm does not fit inside the root circle '
                f'{2e3 * self.root_radius_m:g} mm of a {self.teeth}-tooth gear'
            )

    @property
    def pitch_radius_m(self) -> float:
        """Return the reference (pitch) radius m z / 2 (m)."""
        return self.module_m * self.teeth / 2.0

    @property
    def base_radius_m(self) -> float:
        """Return the base-circle radius (m)."""
        return self.pitch_radius_m * math.cos(self.pressure_angle_rad)

    @property
    def tip_radius_m(self) -> float:
        """Return the addendum (tip) radius (m)."""
        return self.pitch_radius_m + self.module_m * (self.addendum_coef + self.profile_shift)

    @property
    def root_radius_m(self) -> float:
        """Return the root (dedendum) radius (m)."""
        return self.pitch_radius_m - self.module_m * (
            self.addendum_coef + self.dedendum_clearance_coef - self.profile_shift
        )

    @property
    def half_base_angle_rad(self) -> float:
        """Return the half tooth angle at the base circle, pi/(2z) + inv(a0) + 2x tan(a0)/z."""
        a0 = self.pressure_angle_rad
        return (
            math.pi / (2 * self.teeth)
            + float(involute(a0))
            + 2 * self.profile_shift * math.tan(a0) / self.teeth
        )

    @property
    def base_pitch_m(self) -> float:
        """Return the base pitch pi m cos(alpha0) (m)."""
        return math.pi * self.module_m * math.cos(self.pressure_angle_rad)

    def inertia_kg_m2(self, material: Material) -> float:
        """Return the polar inertia of a disc of pitch diameter with bore (kg m^2)."""
        d = 2 * self.pitch_radius_m
        return math.pi / 32 * material.density_kg_m3 * self.face_width_m * (d**4 - self.bore_m**4)


@dataclass(frozen=True)
class MeshGeometry:
    """Line-of-action geometry of a gear pair at standard centre distance.

    Attributes
    ----------
    center_distance_m : float
        a = (z1 + z2) m / 2 (m).
    working_pressure_angle_rad : float
        alpha_w (= alpha0 for standard centre distance and x = 0).
    t1_a_m, t1_e_m : float
        Start (A) and end (E) of contact measured from the driver's tangent point T1 (m).
    contact_length_m : float
        Length of the path of contact (m).
    contact_ratio : float
        Transverse contact ratio epsilon.
    """

    center_distance_m: float
    working_pressure_angle_rad: float
    t1_t2_m: float
    t1_a_m: float
    t1_e_m: float
    contact_length_m: float
    base_pitch_m: float
    contact_ratio: float


def mesh_geometry(driver: Gear, driven: Gear) -> MeshGeometry:
    """Return the contact geometry of ``driver`` with ``driven`` at standard centre distance.

    Raises
    ------
    ParameterError
        If module or pressure angle differ, or the contact ratio is not in (1, 2).
    """
    if not math.isclose(driver.module_m, driven.module_m) or not math.isclose(
        driver.pressure_angle_rad, driven.pressure_angle_rad
    ):
        raise ParameterError('meshing gears need the same module and pressure angle')
    a = (driver.teeth + driven.teeth) * driver.module_m / 2.0
    alpha_w = driver.pressure_angle_rad
    t1t2 = a * math.sin(alpha_w)
    t1a = t1t2 - math.sqrt(driven.tip_radius_m**2 - driven.base_radius_m**2)
    t1e = math.sqrt(driver.tip_radius_m**2 - driver.base_radius_m**2)
    length = t1e - t1a
    pb = driver.base_pitch_m
    eps = length / pb
    if not 1.0 < eps < 2.0:
        raise ParameterError(
            f'contact ratio {eps:.3f} outside (1, 2): the PE model covers 1-2 pairs'
        )
    return MeshGeometry(a, alpha_w, t1t2, t1a, t1e, length, pb, eps)


# Sainsot, Velex & Duverger (2004) fillet-foundation coefficients: X* = A/theta_f^2 + B h_f^2
# + C h_f/theta_f + D/theta_f + E h_f + F for X in (L, M, P, Q).
_SAINSOT = {
    'L': (-5.574e-5, -1.9986e-3, -2.3015e-4, 4.7702e-3, 0.0271, 6.8045),
    'M': (60.111e-5, 28.100e-3, -83.431e-4, -9.9256e-3, 0.1624, 0.9086),
    'P': (-50.952e-5, 185.50e-3, 0.0538e-4, 53.300e-3, 0.2895, 0.9236),
    'Q': (-6.2042e-5, 9.0889e-3, -4.0964e-4, 7.8297e-3, -0.1472, 0.6904),
}


@dataclass(frozen=True)
class ToothCompliance:
    """Compliances (m/N) of one tooth at a contact position: bending, shear, axial, fillet."""

    bending: FloatArray
    shear: FloatArray
    axial: FloatArray
    fillet: FloatArray

    @property
    def total(self) -> FloatArray:
        """Return the sum of the four compliances (m/N)."""
        return np.asarray(self.bending + self.shear + self.axial + self.fillet)


def _tooth_profile(gear: Gear, n: int = 4000) -> tuple[FloatArray, FloatArray]:
    """Return (y, h) along the tooth centre line from the root circle to the tip (m).

    Below the base circle the tooth continues as a radial segment of constant half
    thickness h_b = r_b sin(alpha2) (the improved model of Chen & Shao 2011).
    """
    rb, rf, ra = gear.base_radius_m, gear.root_radius_m, gear.tip_radius_m
    alpha2 = gear.half_base_angle_rad
    h_b = rb * math.sin(alpha2)
    y_b = rb * math.cos(alpha2)
    alpha_a = math.acos(rb / ra)
    alpha_r = np.linspace(0.0, alpha_a, n)
    r = rb / np.cos(alpha_r)
    psi = alpha2 - involute(alpha_r)
    y_inv, h_inv = r * np.cos(psi), r * np.sin(psi)
    if rf < rb:
        y_r = math.sqrt(max(rf**2 - h_b**2, 0.0))
        y_root = np.linspace(y_r, y_b, max(int(n * (y_b - y_r) / (y_inv[-1] - y_r)), 50))[:-1]
        return np.concatenate([y_root, y_inv]), np.concatenate([np.full(y_root.size, h_b), h_inv])
    return y_inv, h_inv


def tooth_compliance(gear: Gear, roll: FloatArray, material: Material) -> ToothCompliance:
    """Return the compliances of one tooth loaded at roll parameters ``roll`` = tan(alpha_c).

    Parameters
    ----------
    gear : Gear
        The loaded gear.
    roll : ndarray
        Roll parameter u = tan(alpha_c) of each contact point (distance from the base-circle
        tangent point along the line of action divided by r_b).
    material : Material
        E and nu; plane stress (E) is used for the beam terms (b/m = 6, see docs/model.md).
    """
    e, nu = material.e_pa, material.poisson
    g = e / (2 * (1 + nu))
    width = gear.face_width_m
    rb, rf = gear.base_radius_m, gear.root_radius_m
    alpha2 = gear.half_base_angle_rad
    y, h = _tooth_profile(gear)
    roll = np.atleast_1d(np.asarray(roll, dtype=np.float64))
    alpha1 = roll - alpha2
    y_c = rb * ((alpha1 + alpha2) * np.sin(alpha1) + np.cos(alpha1))
    h_c = rb * ((alpha1 + alpha2) * np.cos(alpha1) - np.sin(alpha1))
    bending = np.empty(roll.size)
    shear = np.empty(roll.size)
    axial = np.empty(roll.size)
    for i in range(roll.size):
        inside = y <= y_c[i]
        yi = np.append(y[inside], y_c[i])
        hi = np.append(h[inside], np.interp(y_c[i], y, h))
        ai, ii = 2 * width * hi, (2.0 / 3.0) * width * hi**3
        c1, s1 = math.cos(alpha1[i]), math.sin(alpha1[i])
        moment = (y_c[i] - yi) * c1 - h_c[i] * s1
        bending[i] = trapezoid(moment**2 / (e * ii), yi)
        shear[i] = trapezoid(1.2 * c1**2 / (g * ai), yi)
        axial[i] = trapezoid(s1**2 / (e * ai), yi)
    # Fillet foundation (Sainsot et al. 2004).
    a0 = gear.pressure_angle_rad
    theta_f = (
        math.pi / 2
        + 2 * math.tan(a0) * (gear.addendum_coef - gear.cutter_tip_radius_coef)
        + 2 * gear.cutter_tip_radius_coef / math.cos(a0)
    ) / gear.teeth
    h_f = rf / (gear.bore_m / 2)
    coef = {
        k: a / theta_f**2 + b * h_f**2 + c * h_f / theta_f + d / theta_f + ee * h_f + f
        for k, (a, b, c, d, ee, f) in _SAINSOT.items()
    }
    u_f = y_c - h_c * np.tan(alpha1) - rf
    s_f = 2 * rf * theta_f
    ratio = u_f / s_f
    fillet = (np.cos(alpha1) ** 2 / (e * width)) * (
        coef['L'] * ratio**2
        + coef['M'] * ratio
        + coef['P'] * (1 + coef['Q'] * np.tan(alpha1) ** 2)
    )
    return ToothCompliance(bending, shear, axial, fillet)


def hertz_stiffness(material: Material, face_width_m: float) -> float:
    """Return the load-independent Hertzian contact stiffness pi E L / (4 (1 - nu^2)) (N/m)."""
    return math.pi * material.e_pa * face_width_m / (4 * (1 - material.poisson**2))


@dataclass(frozen=True)
class StiffnessCurve:
    """Mesh stiffness over one mesh cycle, tau = 0 at the entry of a new tooth pair.

    Attributes
    ----------
    tau : ndarray, shape (M,)
        Mesh-cycle position in [0, 1).
    stiffness_n_m : ndarray, shape (M,)
        Mesh stiffness (N/m).
    contact_ratio : float
        Transverse contact ratio.
    """

    tau: FloatArray
    stiffness_n_m: FloatArray
    contact_ratio: float

    @property
    def mean_n_m(self) -> float:
        """Return the mean mesh stiffness (N/m)."""
        return float(np.mean(self.stiffness_n_m))


def pair_stiffness(driver: Gear, driven: Gear, s_m: FloatArray, material: Material) -> FloatArray:
    """Return the stiffness (N/m) of one tooth pair in contact at distances ``s_m`` from A."""
    geom = mesh_geometry(driver, driven)
    s = np.asarray(s_m, dtype=np.float64)
    u1 = (geom.t1_a_m + s) / driver.base_radius_m
    u2 = (geom.t1_t2_m - geom.t1_a_m - s) / driven.base_radius_m
    width = min(driver.face_width_m, driven.face_width_m)
    compliance = (
        1.0 / hertz_stiffness(material, width)
        + tooth_compliance(driver, u1, material).total
        + tooth_compliance(driven, u2, material).total
    )
    return np.asarray(1.0 / compliance)


def pe_mesh_stiffness(
    driver: Gear, driven: Gear, material: Material = Material(), points: int = 512
) -> StiffnessCurve:
    """Return the mesh stiffness curve by the potential-energy method.

    The pairs in contact at cycle position tau sit at s = (tau + j) p_b (j = 0, 1) along the
    path of contact; their stiffnesses add (linear load sharing).
    """
    geom = mesh_geometry(driver, driven)
    tau = np.arange(points) / points
    k = np.zeros(points)
    for j in range(2):
        s = (tau + j) * geom.base_pitch_m
        inside = s <= geom.contact_length_m
        k[inside] += pair_stiffness(driver, driven, s[inside], material)
    return StiffnessCurve(tau, k, geom.contact_ratio)


def rectangular_mesh_stiffness(
    single_n_m: float, double_n_m: float, contact_ratio: float, points: int = 512
) -> StiffnessCurve:
    """Return the rectangular wave: ``double_n_m`` for tau < eps - 1, else ``single_n_m``."""
    if not 1.0 < contact_ratio < 2.0:
        raise ParameterError(f'contact ratio must be in (1, 2), got {contact_ratio}')
    tau = np.arange(points) / points
    k = np.where(tau < contact_ratio - 1.0, double_n_m, single_n_m).astype(np.float64)
    return StiffnessCurve(tau, k, contact_ratio)


@dataclass(frozen=True)
class FourierSeries:
    """k(phi) = mean + sum_n amplitude_n cos(n phi + phase_n), phi = 2 pi tau (one mesh cycle)."""

    mean: float
    amplitude: FloatArray
    phase_rad: FloatArray

    @property
    def ratios(self) -> FloatArray:
        """Return kappa_n = amplitude_n / mean."""
        return np.asarray(self.amplitude / self.mean)

    def evaluate(self, tau: FloatArray, lanczos: bool = False) -> FloatArray:
        """Return the series at cycle positions ``tau`` (optionally with Lanczos sigma factors)."""
        n = np.arange(1, self.amplitude.size + 1)
        sigma = np.sinc(n / (self.amplitude.size + 1)) if lanczos else np.ones(n.size)
        phase = 2 * np.pi * np.outer(np.asarray(tau), n) + self.phase_rad
        return np.asarray(self.mean + (np.cos(phase) * (sigma * self.amplitude)).sum(axis=1))


def fourier_series(curve: StiffnessCurve, harmonics: int) -> FourierSeries:
    """Return the first ``harmonics`` Fourier terms of a uniformly sampled stiffness curve."""
    m = curve.tau.size
    if not 0 <= harmonics <= m // 2:
        raise ParameterError(f'harmonics must be in [0, {m // 2}] for {m} points, got {harmonics}')
    spectrum = np.fft.rfft(curve.stiffness_n_m) / m
    coeff = spectrum[1 : harmonics + 1]
    amplitude = 2 * np.abs(coeff)
    if harmonics == m // 2 and m % 2 == 0:
        amplitude[-1] /= 2  # the Nyquist term is not doubled
    return FourierSeries(float(spectrum[0].real), amplitude, np.angle(coeff))


# ISO 1328-1:1995 tolerances (um) for grade 5 with d, m, b in mm; grade Q scales by 2**((Q-5)/2).
def iso1328_tolerances_um(
    pitch_diameter_mm: float,
    module_mm: float,
    face_width_mm: float,
    grade: int,
    contact_ratio: float = 1.6,
) -> dict[str, float]:
    """Return the ISO 1328-1:1995 flank tolerances of a gear in micrometres.

    Evaluated at the gear's own d, m, b (the standard rounds values for size ranges; the exact
    formulas are used here). Keys: ``f_pt`` (single pitch), ``F_p`` (total cumulative pitch),
    ``F_alpha`` (total profile), ``f_f_alpha`` (profile form), ``f_H_alpha`` (profile slope),
    ``F_beta`` (helix), ``f_i_prime`` (tooth-to-tooth tangential composite), ``F_i_prime``
    (total tangential composite), ``F_r`` (runout).

    Raises
    ------
    ParameterError
        If the grade is not in 0..12 or a dimension is not positive.
    """
    if not isinstance(grade, int) or not 0 <= grade <= 12:
        raise ParameterError(f'ISO 1328 accuracy grade must be an integer 0..12, got {grade!r}')
    if min(pitch_diameter_mm, module_mm, face_width_mm) <= 0:
        raise ParameterError('ISO 1328 needs positive d, m and b')
    d, m, b = pitch_diameter_mm, module_mm, face_width_mm
    scale = 2.0 ** ((grade - 5) / 2.0)
    f_pt = 0.3 * (m + 0.4 * math.sqrt(d)) + 4
    big_fp = 0.3 * m + 1.25 * math.sqrt(d) + 7
    f_alpha = 3.2 * math.sqrt(m) + 0.22 * math.sqrt(d) + 0.7
    f_f_alpha = 2.5 * math.sqrt(m) + 0.17 * math.sqrt(d) + 0.5
    f_h_alpha = 2 * math.sqrt(m) + 0.14 * math.sqrt(d) + 0.5
    f_beta = 0.1 * math.sqrt(d) + 0.63 * math.sqrt(b) + 4.2
    k = 0.2 * (contact_ratio + 4) / contact_ratio if contact_ratio < 4 else 0.4
    f_i = k * (4.3 + f_pt + f_alpha)
    values = {
        'f_pt': f_pt,
        'F_p': big_fp,
        'F_alpha': f_alpha,
        'f_f_alpha': f_f_alpha,
        'f_H_alpha': f_h_alpha,
        'F_beta': f_beta,
        'f_i_prime': f_i,
        'F_i_prime': big_fp + f_i,
        'F_r': 0.8 * big_fp,
    }
    return {key: value * scale for key, value in values.items()}


def idler_mesh_phase(idler: Gear, output_gear: Gear, layout_angle_rad: float) -> float:
    """Return gamma, the mesh-cycle offset of mesh 2-3 against mesh 1-2 (docs/model.md).

    gamma = frac{ z2 (psi + 2 alpha_w + 2 alpha2) / (2 pi) - (d_A12 + d_B23) / p_b }, with psi
    the angle at the idler centre from O2->O3 to O2->O1 (counter-clockwise idler), alpha2 the
    idler's half base-tooth angle (the opposite-flank term), d_A12 = sqrt(r_a2^2 - r_b2^2) the
    start of mesh 1-2 from the idler's tangent point and d_B23 = a23 sin(alpha_w) -
    sqrt(r_a3^2 - r_b3^2) that of mesh 2-3. Very sensitive to the layout: one degree of psi
    moves gamma by z2 / 360.
    """
    geom23 = mesh_geometry(idler, output_gear)
    alpha_w = geom23.working_pressure_angle_rad
    d_a12 = math.sqrt(idler.tip_radius_m**2 - idler.base_radius_m**2)
    d_b23 = geom23.center_distance_m * math.sin(alpha_w) - math.sqrt(
        output_gear.tip_radius_m**2 - output_gear.base_radius_m**2
    )
    z2 = idler.teeth
    value = z2 * (layout_angle_rad + 2 * alpha_w + 2 * idler.half_base_angle_rad) / (2 * math.pi)
    value -= (d_a12 + d_b23) / idler.base_pitch_m
    return value % 1.0
