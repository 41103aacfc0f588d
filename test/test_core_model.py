"""The torsional model against analytic answers, an eigen solution and DOP853."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg

from gerotor_ros.core.errors import ParameterError
from gerotor_ros.core.model.analysis import Protocol, analyse_operating_point
from gerotor_ros.core.model.kernel import rhs_array
from gerotor_ros.core.model.params import ModelParams
from gerotor_ros.core.model.profile import SpeedProfile
from gerotor_ros.core.model.simulator import Simulator, reference_solution
from gerotor_ros.core.model.train import build_gear_train
from gerotor_ros.core.signal.spectra import harmonic_amplitudes

FS = 51200.0
LINEAR = dict(stiffness_harmonics=0, ste_scale=0.0, fluctuation_factor=0.0)


def _mass_stiffness(train):
    """Independent 5-DOF chain matrices (motor, gear 1, idler, gear 3, rotor), mean stiffness."""
    p = train.params
    rb1, rb2, rb3 = train.base_radii
    j1, j2, j3 = train.inertias
    k12, k23 = train.mean_stiffness
    mass = np.diag([p.motor_inertia_kg_m2, j1, j2, j3, p.pump_inertia_kg_m2])
    # Shaft and motor coupling in series: compliances add.
    ks1 = 1 / (1 / p.input_shaft_stiffness_nm_rad + 1 / p.coupling_stiffness_nm_rad)
    ks3 = p.pump_shaft_stiffness_nm_rad
    stiff = np.zeros((5, 5))
    for i, j, k in ((0, 1, ks1), (3, 4, ks3)):
        stiff[np.ix_([i, j], [i, j])] += k * np.array([[1, -1], [-1, 1]])
    for i, j, ri, rj, k in ((1, 2, rb1, rb2, k12), (2, 3, rb2, rb3, k23)):
        v = np.zeros(5)
        v[i], v[j] = ri, -rj
        stiff += k * np.outer(v, v)
    return mass, stiff


@pytest.mark.parametrize('coupling', [1e12, 3.5e3])
def test_natural_frequencies_match_the_eigen_solution_and_the_reference_values(coupling):
    params = ModelParams.from_mapping(
        coupling_stiffness_nm_rad=coupling,
        drive_mode='motor',
        motor_slope_nm_s_rad=1e-3,
        damping_ratio_mesh12=0.0,
        damping_ratio_mesh23=0.0,
        damping_ratio_input_shaft=0.0,
        damping_ratio_pump_shaft=0.0,
        **LINEAR,
    )
    sim = Simulator(params, SpeedProfile(700.0))
    mass, stiff = _mass_stiffness(sim.train)
    eig = np.sort(np.sqrt(np.abs(scipy.linalg.eigh(stiff, mass, eigvals_only=True)))) / (2 * np.pi)
    if coupling > 1e9:  # rigid coupling: the spec's 5-DOF chain
        assert eig[1:] == pytest.approx([617, 1603, 6192, 10480], rel=0.01)
    else:  # the flexible coupling puts the input-shaft mode below the lowest mesh frequency
        assert 300 < eig[1] < 0.6 * 700
        assert eig[2:] == pytest.approx([1603, 6192, 10480], rel=0.03)
    # Linearise the compiled right-hand side at static equilibrium (central differences).
    y0 = sim.state.copy()
    jac = np.zeros((10, 10))
    for i in range(10):
        h = 1e-9 if i < 5 else 1e-6
        up, dn = y0.copy(), y0.copy()
        up[i] += h
        dn[i] -= h
        jac[:, i] = (
            rhs_array(0.0, up, sim.packed, sim.tables) - rhs_array(0.0, dn, sim.packed, sim.tables)
        ) / (2 * h)
    lam = np.linalg.eigvals(jac)
    freqs = np.sort(np.abs(lam.imag[lam.imag > 1.0])) / (2 * np.pi)
    assert freqs == pytest.approx(eig[1:], rel=1e-4)


def test_static_deflection_is_backlash_plus_load_over_stiffness():
    params = ModelParams.from_mapping(**LINEAR)
    sim = Simulator(params, SpeedProfile(700.0))
    out = sim.run(4000)
    w = params.drag_torque_nm / sim.train.base_radii[2]
    assert w == pytest.approx(133.0, abs=0.1)
    expected = params.half_backlash_12_m + w / sim.train.mean_stiffness[0]
    assert out['dte12_m'] == pytest.approx(np.full(4000, expected), abs=1e-12)
    assert out['w12_n'] == pytest.approx(np.full(4000, w), rel=1e-6)
    assert out['w23_n'] == pytest.approx(np.full(4000, w), rel=1e-6)
    assert out['input_torque_nm'] == pytest.approx(
        np.full(4000, w * sim.train.base_radii[0]), rel=1e-6
    )


@pytest.mark.parametrize('rpm', [1000.0, 2300.0])
def test_the_dte_spectrum_peaks_at_the_mesh_frequency(rpm):
    sim = Simulator(ModelParams.from_mapping(), SpeedProfile(rpm))
    sim.run(int(0.2 * FS))
    dte = sim.run(int(0.5 * FS))['dte12_m']
    freqs = np.fft.rfftfreq(dte.size, 1 / FS)
    peak = freqs[np.argmax(np.abs(np.fft.rfft((dte - dte.mean()) * np.hanning(dte.size))))]
    assert peak == pytest.approx(36 * rpm / 60, abs=FS / dte.size)


def test_quasi_static_drag_fluctuation_is_transmitted_with_the_dynamic_factor():
    lam = 1.0  # peak-to-peak over mean: the drag amplitude is 1.5 N m at f_p = 70 Hz
    params = ModelParams.from_mapping(stiffness_harmonics=0, ste_scale=0.0, fluctuation_factor=lam)
    sim = Simulator(params, SpeedProfile(700.0))
    sim.run(int(0.3 * FS))
    w23 = sim.run(int(70 * 0.5) * int(FS / 70))['w23_n']  # whole pump cycles
    f_p = 70.0
    amplitude = harmonic_amplitudes(w23, FS, f_p, 1)[0]
    # chi = 1 / (1 - (f_p / f_1)^2) with the first torsional mode f_1 = 617 Hz (docs/model.md, "Equations of motion").
    chi = 1 / (1 - (f_p / 617.0) ** 2)
    static = lam / 2 * params.drag_torque_nm / sim.train.base_radii[2]
    assert amplitude == pytest.approx(chi * static, rel=0.02)
    assert np.mean(w23) == pytest.approx(params.drag_torque_nm / sim.train.base_radii[2], rel=1e-3)


def test_fixed_step_rk4_agrees_with_dop853_where_contact_is_kept():
    sim = Simulator(ModelParams.from_mapping(), SpeedProfile(700.0))
    sim.run(int(100 / 420 * FS))  # settle: 100 mesh periods
    n = int(25 / 420 * FS)
    ref = reference_solution(sim, n, rtol=1e-9, atol=1e-13)
    fixed = sim.run(n)
    assert np.all(fixed['contact12'] == 1)
    for key in ('a12_m_s2', 'a23_m_s2', 'w12_n'):
        rms_fixed = np.std(fixed[key])
        rms_ref = np.std(ref[key])
        assert rms_fixed == pytest.approx(rms_ref, rel=0.01), key
    assert fixed['dte12_m'] == pytest.approx(ref['dte12_m'], abs=1e-9)


def test_chunked_runs_are_bit_identical_to_one_long_run():
    params = ModelParams.from_mapping(
        fluctuation_factor=3.0, drive_mode='motor', eccentricity_scale=0.5
    )
    profile = SpeedProfile(700.0, 2000.0, 0.02, 0.1)
    whole = Simulator(params, profile).run(9000).data
    sim = Simulator(params, profile)
    rng = np.random.default_rng(4)
    parts, done = [], 0
    while done < 9000:
        n = min(int(rng.integers(1, 1500)), 9000 - done)
        parts.append(sim.run(n).data)
        done += n
    assert np.array_equal(np.vstack(parts), whole)


def test_a_ramp_follows_the_speed_profile_and_excitations_stay_angle_locked():
    profile = SpeedProfile(700.0, 1400.0, 0.05, 0.2)
    sim = Simulator(ModelParams.from_mapping(), profile)
    out = sim.run(int(0.4 * FS))
    rpm = out['omega1_rad_s'] * 60 / (2 * np.pi)
    assert np.mean(rpm[-2000:]) == pytest.approx(1400.0, rel=2e-3)
    assert np.mean(rpm[:2000]) == pytest.approx(700.0, rel=2e-3)
    # The input angle integrates the reference: 700 rpm for 0.05 s, ramp, then 1400 rpm.
    expected_rev = 700 / 60 * 0.05 + 1050 / 60 * 0.2 + 1400 / 60 * (out.t[-1] - 0.25)
    assert out['theta1_rad'][-1] / (2 * np.pi) == pytest.approx(expected_rev, abs=1e-3)


def test_a_measured_speed_profile_is_followed_and_integrated_exactly():
    # The ramp above as measured points: the tabulated reference must give the same motion.
    ramp = SpeedProfile(700.0, 1400.0, 0.05, 0.2)
    times = np.array([0.0, 0.05, 0.25, 0.4])
    table = SpeedProfile.tabulated(times, np.array([700.0, 700.0, 1400.0, 1400.0]), 0.01)
    a = Simulator(ModelParams.from_mapping(), ramp).run(int(0.4 * FS))
    b = Simulator(ModelParams.from_mapping(), table).run(int(0.4 * FS))
    assert np.max(np.abs(a['theta1_rad'] - b['theta1_rad'])) < 1e-6
    assert np.max(np.abs(a['omega1_rad_s'] - b['omega1_rad_s'])) < 1e-2
    # A profile that is no ramp: the angle is the speed's integral (trapezoids of the knots).
    t = np.linspace(0.0, 0.3, 7)
    rpm = 800.0 + 300.0 * np.sin(2 * np.pi * t / 0.3)
    wavy = SpeedProfile.tabulated(t, rpm, 0.05)
    out = Simulator(ModelParams.from_mapping(), wavy).run(int(0.35 * FS))
    i = int(0.3 * FS) - 1
    expected = np.sum(0.5 * (rpm[1:] + rpm[:-1]) * 0.05) / 60
    assert out['theta1_rad'][i] / (2 * np.pi) == pytest.approx(expected, abs=1e-3)
    speed = out['omega1_rad_s'] * 60 / (2 * np.pi)
    assert np.mean(speed[-1000:]) == pytest.approx(rpm[-1], rel=3e-3)  # last speed held
    assert wavy.speed_rpm(0.125) == pytest.approx(np.interp(0.125, t, rpm))


def test_impacts_are_reported_at_entries_into_contact():
    sim = Simulator(ModelParams.from_mapping(), SpeedProfile(3000.0))
    sim.run(int(0.1 * FS))
    out = sim.run(int(0.2 * FS))
    s = out['contact12']
    entries = np.count_nonzero((s[1:] != 0) & (s[:-1] == 0))
    hits = out['impact12_m_s'][1:]
    assert entries > 50
    assert np.count_nonzero(hits) >= entries
    assert np.all(hits[hits != 0] > 0)  # without back-side contact every impact is drive-side


def test_study_findings_at_the_speed_extremes():
    # The spec's prototype chain has no coupling compliance (its gamma, 0.37, is the default).
    params = ModelParams.from_mapping(coupling_stiffness_nm_rad=1e12)
    train = build_gear_train(params)
    low = analyse_operating_point(params, 700.0, Protocol(), train).summary
    high = analyse_operating_point(params, 3000.0, Protocol(), train).summary
    assert low['mesh_frequency_hz'] == 420.0 and low['pump_frequency_hz'] == 70.0
    assert low['impact_regime'] == 'none' and low['contact_loss_ratio'] == 0.0
    # Reference prototype of the model reconstruction (its prototype results, docs/model.md): 147 m/s^2 at 700 rpm (this model: 152).
    assert low['acc_rms_m_s2'] == pytest.approx(147.0, rel=0.05)
    assert high['impact_regime'] == 'single_sided' and high['back_contact_ratio'] == 0.0
    assert high['acc_rms_m_s2'] > 10 * low['acc_rms_m_s2']
    kte = np.asarray(low['kte_harmonics_m'])
    assert np.sum(kte[:3] ** 2) / np.sum(kte**2) > 0.9  # first three mesh harmonics dominate
    assert low['rms1'] ** 2 + low['rms2'] ** 2 == pytest.approx(low['acc_rms_m_s2'] ** 2, rel=0.02)


@pytest.mark.parametrize(
    ('change', 'message'),
    [
        ({'half_backlash_12_m': -1e-4}, "'half_backlash_12_m': value -0.0001 m is outside"),
        ({'teeth_idler': 0}, "'teeth_idler': value 0 is outside the allowed range"),
        ({'damping_ratio_mesh23': 1.0}, "'damping_ratio_mesh23': value 1.0 is outside"),
        ({'drive_mode': 'turbo'}, "is not one of 'kinematic', 'motor'"),
        ({'ste_weights': []}, 'at least one harmonic'),
        ({'bore_output_m': 0.2}, 'does not fit inside the root circle'),
    ],
)
def test_bad_model_parameters_are_rejected_clearly(change, message):
    with pytest.raises(ParameterError, match='.') as err:
        build_gear_train(ModelParams.from_mapping(**change))
    assert message in str(err.value)


def test_bad_speed_and_solver_settings_are_rejected():
    params = ModelParams.from_mapping()
    with pytest.raises(ParameterError, match='input speed must be in'):
        SpeedProfile(0.0)
    with pytest.raises(ParameterError, match='ramp needs a positive duration'):
        SpeedProfile(700.0, 3000.0)
    with pytest.raises(ParameterError, match='tabulated profile needs two'):
        SpeedProfile.tabulated(np.array([0.0]), np.array([700.0]), 0.05)
    with pytest.raises(ParameterError, match='input speed must be in'):
        SpeedProfile.tabulated(np.array([0.0, 1.0]), np.array([700.0, -5.0]), 0.05)
    with pytest.raises(ParameterError, match='substeps must be'):
        Simulator(params, SpeedProfile(700.0), substeps=0)


@pytest.mark.parametrize(
    'extra',
    [
        {},
        {'ste_modulation_depth': [0.4, 0.2, 0.0], 'ste_modulation_width_teeth': 3.0},
        {'ste_modulation_depth': [0.3, 0.0, 0.3], 'runout_um': [10.0, 5.0, 3.0]},
    ],
)
def test_elastic_acceleration_is_total_minus_the_ste_second_derivative(extra):
    """a_elastic = a - d2e/dt2 with e = KTE - DTE, differentiated numerically (independent)."""
    params = ModelParams.from_mapping(fluctuation_factor=1.0, **extra)
    fs = 8 * FS  # fine sampling: the central-difference error is below 0.3 % here
    sim = Simulator(params, SpeedProfile(1500.0), fs, 2)
    sim.run(20000)
    rec = sim.run(40000)
    for mesh in ('12', '23'):
        ste = rec[f'kte{mesh}_m'] - rec[f'dte{mesh}_m']
        second = np.gradient(np.gradient(ste, 1 / fs), 1 / fs)
        expected = (rec[f'a{mesh}_m_s2'] - second)[10:-10]
        got = rec[f'a{mesh}_elastic_m_s2'][10:-10]
        assert np.max(np.abs(got - expected)) < 0.01 * np.std(second)
        assert np.std(got) < np.std(rec[f'a{mesh}_m_s2'])  # the STE part is removed


def test_ste_modulation_follows_the_gear_angle():
    """A sinusoidal modulation by gear 1 makes the mesh 1-2 STE s(z1 theta1) (1 + mu cos theta1)."""
    mu = 0.5
    params = ModelParams.from_mapping(**LINEAR | {'ste_scale': 1.0})
    params = params.replace(ste_modulation_depth=[mu, 0.0, 0.0])
    sim = Simulator(params, SpeedProfile(700.0), FS, 4)
    sim.run(2048)
    rec = sim.run(20000)
    amps12, amps23 = sim.train.ste_amplitudes_m
    n = np.arange(1, amps12.size + 1)
    theta1, theta2 = rec['theta1_rad'], rec['theta2_rad']
    s12 = np.cos(np.outer(params.teeth_input * theta1, n)) @ amps12
    expected12 = s12 * (1 + mu * np.cos(theta1))
    scale = np.max(np.abs(expected12))
    assert rec['kte12_m'] - rec['dte12_m'] == pytest.approx(expected12, abs=1e-4 * scale)
    # Mesh 2-3 does not involve gear 1: unmodulated.
    phase23 = params.teeth_idler * theta2 + 2 * np.pi * params.mesh_phase_offset
    expected23 = np.cos(np.outer(phase23, n)) @ amps23
    assert rec['kte23_m'] - rec['dte23_m'] == pytest.approx(expected23, abs=1e-4 * scale)


def test_runout_lists_need_one_value_per_gear():
    with pytest.raises(ParameterError, match='3 values'):
        ModelParams.from_mapping(runout_um=[1.0, 2.0])
