"""The compiled right-hand side and RK4 kernel of the gear-train model, and its data layout.

The packed parameter vector's layout (``PARAMETER_LAYOUT`` and the index constants), the
table rows and the output columns live here beside the numba kernels that read them: numba's
on-disk cache is invalidated only by a change of the file that defines a compiled function,
so a layout constant kept in another module could change without the cached kernels
noticing. Packing the vector and the tables is :mod:`~gerotor_ros.core.model.simulator`'s.

State (always 10 values, SI): deviations q = theta - ratio * theta_ref(t) of the input gear,
idler, output gear, pump rotor and motor, then their rates. In the kinematic drive the motor
follows theta_ref exactly (q_m = 0); in the motor drive it obeys a slip-line torque law. The
fixed-step RK4 kernel carries its state explicitly, so a run split into any number of calls
gives bit-identical samples.
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numpy.typing import NDArray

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

# Layout of the packed parameter vector handed to the compiled kernel (names in order).
PARAMETER_LAYOUT = (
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
def run_kernel(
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


@numba.njit(cache=True, error_model='numpy')
def rhs_array(t: float, y: FloatArray, P: FloatArray, T: FloatArray) -> FloatArray:
    dy = np.empty(10)
    aux = np.empty(12)
    _rhs(t, y, P, T, dy, aux)
    return dy


@numba.njit(cache=True, error_model='numpy')
def aux_array(t: float, y: FloatArray, P: FloatArray, T: FloatArray) -> FloatArray:
    dy = np.empty(10)
    aux = np.empty(12)
    _rhs(t, y, P, T, dy, aux)
    return aux
