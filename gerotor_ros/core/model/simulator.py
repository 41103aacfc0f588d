"""Streaming simulator of the torsional model (input gear -> idle gear -> output gear, gerotor).

Five inertias in series (docs/model.md): motor J_m - input shaft (k_s1, c_s1) - input gear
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

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from gerotor_ros.core.errors import ParameterError
from gerotor_ros.core.model.kernel import (
    COL,
    OUTPUTS,
    PARAMETER_LAYOUT,
    RUNOUT_PHASES_RAD,
    TABLE_POINTS,
    TABLE_ROWS,
    aux_array,
    rhs_array,
    run_kernel,
)
from gerotor_ros.core.model.params import ModelParams
from gerotor_ros.core.model.profile import SpeedProfile
from gerotor_ros.core.model.train import GearTrain, build_gear_train

FloatArray = NDArray[np.float64]


def pack_parameters(train: GearTrain, profile: SpeedProfile) -> FloatArray:
    """Return the parameter vector of the compiled kernel (layout ``PARAMETER_LAYOUT``)."""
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
    return np.concatenate([[float(values[name]) for name in PARAMETER_LAYOUT], profile.table()])


def kernel_tables(train: GearTrain) -> FloatArray:
    return np.ascontiguousarray(np.stack([train.tables[k] for k in TABLE_ROWS]), dtype=np.float64)


def static_equilibrium(train: GearTrain) -> FloatArray:
    """Return the state of static equilibrium at t = 0 (docs/model.md, "Solver and outputs").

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
        RK4 steps per output sample (4 recommended at 51.2 kHz, docs/model.md).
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
        self.tables = kernel_tables(self.train)
        self.state = static_equilibrium(self.train)
        self.sample_index = 0

    def run(self, n_samples: int) -> SimulationResult:
        """Advance by ``n_samples`` output samples and return them."""
        if n_samples < 0:
            raise ParameterError(f'n_samples must be >= 0, got {n_samples}')
        out = np.empty((n_samples, len(OUTPUTS)))
        run_kernel(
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
        lambda t, y: rhs_array(t, y, P, T),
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
        aux = aux_array(t_eval[i], sol.y[:, i], P, T)
        out[i, COL['dte12_m']] = aux[0]
        out[i, COL['dte23_m']] = aux[1]
        out[i, COL['w12_n']] = aux[4]
        out[i, COL['w23_n']] = aux[5]
        out[i, COL['a12_m_s2']] = rb1 * aux[8] - rb2 * aux[9]
        out[i, COL['a23_m_s2']] = rb2 * aux[9] - rb3 * aux[10]
    return SimulationResult(t_eval, out)
