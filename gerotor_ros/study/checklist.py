"""The study checklist (docs/study.md): 21 checks, each measured on model or rig runs.

``gerotor model checklist --out DIR`` runs what each item needs, prints one line per item
(``ID PASS|FAIL measured expected``) and the score, and writes ``checklist.json``. The
findings table of docs/study.md is generated from that file (:func:`findings_table`; a test
keeps them in line).

Model items (K, D, F, B, T4) use the model with its defaults and the study's protocol
(500 mesh periods, the last 200 analysed), acceleration = LOA relative acceleration a12 as in
the spec. Rig items (E, T1-T3) run the ``study_rig`` scenario (``config/scenarios``) through
the monitoring pipeline the replay uses: what the accelerometer and the microphone of the
simulated rig give at each speed.

Why this module is long (~740 lines): it is one list of 21 small checks, each beside the
run it measures, then the figure and the findings table made from their results; split,
an item's check and its table row would live apart.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gerotor_ros.core.model.analysis import (
    Protocol,
    analyse_operating_point,
    linear_fit,
    run_sweep,
    simulate_operating_point,
)
from gerotor_ros.core.model.gears import fourier_series
from gerotor_ros.core.model.params import ModelParams
from gerotor_ros.core.model.train import build_gear_train
from gerotor_ros.core.signal.bands import band_rms_from_power, power_spectrum
from gerotor_ros.core.signal.spectra import (
    amplitude_spectrum,
    band_envelope_spectrum,
    envelope,
    harmonic_amplitudes,
    line_amplitude,
    mesh_harmonic_rms,
)
from gerotor_ros.core.signal.tsa import order_spectrum

FloatArray = NDArray[np.float64]
SCHEMA_VERSION = 1
STUDY_RIG = 'study_rig'
"""Scenario of the rig items."""
RIG_SPEEDS_RPM = tuple(float(n) for n in range(700, 3001, 100))
RIG_SWEEP_S = 1.0
"""Analysed seconds per rig speed (band levels and dBA)."""
RIG_TSA_S = 6.0
"""Analysed seconds of the 700 rpm rig run: 64 input-shaft revolutions (5.5 s) for T1-T3."""
TSA_REVS = 64


@dataclass
class Check:
    """One checklist item: ``passed`` with the measured and the expected value as text."""

    id: str
    title: str
    passed: bool
    measured: str
    expected: str

    def __post_init__(self) -> None:
        self.passed = bool(self.passed)  # numpy comparisons give numpy booleans

    def line(self) -> str:
        """Return ``ID PASS|FAIL measured expected``."""
        verdict = 'PASS' if self.passed else 'FAIL'
        return f'{self.id:3s} {verdict} {self.measured} | {self.expected}'


def _spearman(x: list[float] | FloatArray, y: list[float] | FloatArray) -> float:
    return linear_fit(list(map(float, x)), list(map(float, y)))['spearman_rho']


# -- measurements ---------------------------------------------------------------------------
def model_measurements(jobs: int, base: ModelParams | None = None) -> dict[str, Any]:
    """Run the model sweeps and single points the model items need (summaries only).

    ``base``: the model parameters (default: the model's defaults).
    """
    base = base if base is not None else ModelParams.from_mapping()
    proto = Protocol()
    out: dict[str, Any] = {
        'speed': run_sweep('speed', base, proto, jobs=jobs),
        'fluctuation': run_sweep('fluctuation', base, proto, jobs=jobs),
        'backlash': run_sweep('backlash', base, proto, jobs=jobs),
    }
    train = build_gear_train(base)
    curve = train.stiffness_curves[0]
    series = fourier_series(curve, base.stiffness_harmonics)
    out['stiffness'] = {
        'mean_n_m': list(train.mean_stiffness),
        'contact_ratio': list(train.contact_ratios),
        'tau': curve.tau.tolist(),
        'pe': curve.stiffness_n_m.tolist(),
        'series': series.evaluate(curve.tau).tolist(),
    }
    out['kinematics'] = {
        'mesh_hz': train.mesh_frequency_hz(700.0),
        'pump_hz': train.pump_frequency_hz(700.0),
        'teeth': [base.teeth_input, base.teeth_idler, base.teeth_output],
    }
    # D1: kinematic TE at 700 rpm without fluctuation or runout.
    point = analyse_operating_point(base, 700.0, proto)
    kte = point.record['kte12_m']
    harm = np.asarray(point.summary['kte_harmonics_m'][:3])
    out['d1_share'] = float(np.sum(harm**2 / 2) / np.var(kte))
    # D2: acceleration at 700 rpm with half the toleranced gear error (e = [5, 2, 1] um).
    half = base.replace(ste_scale=0.5)
    record, train_half = simulate_operating_point(half, 700.0, proto)
    a12 = record['a12_m_s2']
    freqs, power = power_spectrum(a12 - a12.mean(), proto.sample_rate_hz, 'hann')
    total = band_rms_from_power(freqs, power, proto.band_low_hz, proto.band_high_hz) ** 2
    out['d2_share'] = float(band_rms_from_power(freqs, power, 3000.0, 8000.0) ** 2 / total)
    # Harmonics 1-20 (the analysis reports 10): where the energy clusters.
    out['d2_harmonics'] = harmonic_amplitudes(
        a12, proto.sample_rate_hz, train_half.mesh_frequency_hz(700.0), 20
    ).tolist()
    # F2: envelope of the acceleration at 700 rpm, lambda 3.
    lam3 = simulate_operating_point(base.replace(fluctuation_factor=3.0), 700.0, proto)[0]
    f_env, env = band_envelope_spectrum(lam3['a12_m_s2'], proto.sample_rate_hz, (3000.0, 8000.0))
    f_p = train.pump_frequency_hz(700.0)
    floor = float(np.median(env[(f_env > 10) & (f_env < 1000)]))
    out['f2_envelope_line_to_floor'] = line_amplitude(f_env, env, f_p) / floor
    return out


def _rig_point(task: tuple[float, float, int]) -> dict[str, Any]:
    """Band levels, dBA, spectra and speed ripple of one rig speed (a process-pool task)."""
    from gerotor_ros.core.monitoring.config import MonitoringParams
    from gerotor_ros.study.rig_runs import run_rig, scenario_values

    speed, seconds, revs = task
    params = MonitoringParams().with_tsa(tsa_revs=revs) if revs else None
    run = run_rig(scenario_values(STUDY_RIG, input_speed_rpm=speed), seconds, params=params)
    summary = {name: ch.summary() for name, ch in run.result.channels.items()}
    f_in = speed / 60.0
    f_p = f_in * 36 / 24 * 4
    rpm = run.omega1_rad_s * 60 / (2 * math.pi)
    freqs, amp = amplitude_spectrum(rpm, run.fs)
    point: dict[str, Any] = {
        'speed_rpm': speed,
        'accel': {k: summary['accel_x'][k] for k in ('rms0', 'rms1', 'rms2', 'rms_overall')},
        'dba': summary['mic']['dba'],
        'speed_ripple_rpm': line_amplitude(freqs, amp, f_p),
    }
    if revs:
        point['raw'] = {k: v.tolist() for k, v in run.samples.items() if k != 'tach'}
        point['fs'] = run.fs
        point['tsa'] = {
            ch: {shaft: rec.tsa.tolist() for shaft, rec in run.result.channels[ch].tsa.items()}
            for ch in ('accel_x', 'mic')
        }
        point['n_averages'] = {
            shaft: rec.n_averages for shaft, rec in run.result.channels['mic'].tsa.items()
        }
    return point


def rig_measurements(jobs: int) -> dict[str, Any]:
    """Run the study rig at every speed of the sweep and once long at 700 rpm."""
    tasks = [(n, RIG_SWEEP_S, 0) for n in RIG_SPEEDS_RPM] + [(700.0, RIG_TSA_S, TSA_REVS)]
    if jobs <= 1:
        points = [_rig_point(t) for t in tasks]
    else:
        import multiprocessing

        with multiprocessing.get_context('spawn').Pool(jobs) as pool:
            points = pool.map(_rig_point, tasks)
    return {'sweep': points[:-1], 'long': points[-1]}


# -- the items ------------------------------------------------------------------------------
def _k1(m: dict[str, Any]) -> Check:
    k = m['kinematics']
    z1, z2, z3 = k['teeth']
    f_m, f_p = k['mesh_hz'], k['pump_hz']
    f1 = 700 / 60
    ok = (
        math.isclose(f_m, 420.0)
        and math.isclose(f_p, 70.0)
        and math.isclose(f1 * z1 / z3, 1.5 * f1)
        and math.isclose(f_m / f_p, 6.0)
        and math.isclose(f1 * z1 / z2, f_m / z2)
    )
    return Check(
        'K1',
        'kinematics',
        ok,
        f'f_m {f_m:g} Hz, f_p {f_p:g} Hz at 700 rpm',
        'f_m 420 Hz, f_p 70 Hz, f3 = 1.5 f1, f_m/f_p = 6',
    )


def _k2(m: dict[str, Any]) -> Check:
    s = m['stiffness']
    pe = np.asarray(s['pe'])
    series = np.asarray(s['series'])
    single = pe < 0.5 * (pe.max() + pe.min())
    ripples = []
    for zone in (single, ~single):
        dev = np.diff(np.sign(np.diff(series[zone])))
        ripples.append(int(np.count_nonzero(dev)))
    mean = s['mean_n_m'][0]
    eps = s['contact_ratio']
    ok = (
        abs(mean / 2.1e8 - 1) < 0.05
        and abs(eps[0] - 1.68) < 0.02
        and abs(eps[1] - 1.63) < 0.02
        and min(ripples) >= 2
    )
    return Check(
        'K2',
        'mesh stiffness',
        ok,
        f'mean {mean:.3g} N/m, eps {eps[0]:.3f}/{eps[1]:.3f}, '
        f'10-term ripples {ripples[0]}/{ripples[1]} extrema (single/double zone)',
        'mean 2.1e8 +-5 %, eps 1.68/1.63 +-0.02, Gibbs ripples in both zones',
    )


def _d1(m: dict[str, Any]) -> Check:
    share = m['d1_share']
    return Check(
        'D1',
        'TE led by mesh harmonics 1-3',
        share >= 0.9,
        f'{100 * share:.1f} % of KTE AC power in f_m, 2f_m, 3f_m',
        '>= 90 %',
    )


def _d2(m: dict[str, Any]) -> Check:
    share = m['d2_share']
    power = np.asarray(m['d2_harmonics']) ** 2
    cluster = float(power[11:16].sum() / power[3:11].sum())  # 12-16 against 4-11
    ok = 0.3 <= share <= 0.5 and cluster > 1
    return Check(
        'D2',
        'acceleration clusters 3-8 kHz',
        ok,
        f'3-8 kHz share {100 * share:.0f} %; harmonics 12-16 carry {cluster:.1f} x '
        'the power of 4-11',
        'share 40 +-10 % (e = [5,2,1] um); cluster at harmonics 12-16 (> 4-11)',
    )


STUDY_NO_IMPACT_RPM = (700.0, 800.0, 1000.0)


def _d3(m: dict[str, Any]) -> Check:
    rows = m['speed']
    match = []
    for p in rows:
        expected_loss = p['input_speed_rpm'] not in STUDY_NO_IMPACT_RPM
        loss = p['contact_loss_ratio'] > 0
        match.append(loss == expected_loss and p['back_contact_ratio'] == 0)
    free_ok = all(
        p['contact_loss_ratio'] == 0 for p in rows if p['input_speed_rpm'] in STUDY_NO_IMPACT_RPM
    )
    wrong = [f'{p["input_speed_rpm"]:.0f}' for p, ok in zip(rows, match) if not ok]
    ok = free_ok and sum(match) >= len(rows) - 2
    return Check(
        'D3',
        'impact map over speed',
        ok,
        f'{sum(match)}/{len(rows)} speeds match (mesh 1-2); differ: {", ".join(wrong) or "-"}',
        'no contact loss at 700, 800, 1000 rpm; single-sided at the others '
        '(>= 22/24, the three free speeds all right)',
    )


def _d4(m: dict[str, Any]) -> Check:
    rows = m['speed']
    fit = linear_fit([p['input_speed_rpm'] for p in rows], [p['acc_rms_m_s2'] for p in rows])
    ok = fit['spearman_rho'] > 0.9 and fit['r_squared'] >= 0.9
    return Check(
        'D4',
        'RMS rises about linearly with speed',
        ok,
        f'Spearman {fit["spearman_rho"]:.3f}, R^2 {fit["r_squared"]:.3f}',
        'Spearman > 0.9, R^2 >= 0.9',
    )


def _d5(m: dict[str, Any]) -> Check:
    worst = max(p['back_contact_ratio'] for p in m['speed'])
    return Check(
        'D5',
        'no back-side contact without fluctuation',
        worst == 0,
        f'max BCR {worst:g} over 700-3000 rpm',
        'BCR = 0 at lambda = 0',
    )


def _f1(m: dict[str, Any]) -> Check:
    rows = m['fluctuation']
    rms = {p['fluctuation_factor']: p['acc_rms_m_s2'] for p in rows}
    base = rms[0.0]
    flat = max(abs(rms[lam] / base - 1) for lam in (0.5, 1.0))
    knee = next((lam for lam, v in sorted(rms.items()) if v >= 2 * base), math.inf)
    ok = flat <= 0.2 and 1.5 <= knee <= 3.0
    return Check(
        'F1',
        'critical fluctuation factor',
        ok,
        f'lambda 0.5/1 within {100 * flat:.0f} % of lambda 0; RMS doubles at lambda {knee:g}',
        'first cases within 20 % (the spec: +18 % at lambda 2 is "little"); '
        'knee (RMS x2) at lambda 1.5-3 (torque reversal at 2)',
    )


def _f2(m: dict[str, Any]) -> Check:
    rows = {p['fluctuation_factor']: p for p in m['fluctuation']}
    share0 = rows[0.0]['rms2'] / rows[0.0]['acc_rms_m_s2']
    share3 = rows[3.0]['rms2'] / rows[3.0]['acc_rms_m_s2']
    line = m['f2_envelope_line_to_floor']
    ok = share3 > share0 and line >= 3.0
    return Check(
        'F2',
        'modulation at f_p, energy to the high band',
        ok,
        f'rms2/rms {share0:.2f} -> {share3:.2f} (lambda 0 -> 3); 3-8 kHz envelope line '
        f'at f_p {line:.1f} x floor',
        'rms2/rms rises with lambda; envelope line at f_p >= 3 x floor',
    )


def _backlash_groups(m: dict[str, Any]) -> dict[float, list[dict[str, Any]]]:
    groups: dict[float, list[dict[str, Any]]] = {}
    for p in m['backlash']:
        groups.setdefault(p['fluctuation_factor'], []).append(p)
    return groups


def _b1(m: dict[str, Any]) -> Check:
    spans = {}
    for lam, group in _backlash_groups(m).items():
        if lam < 3:
            rms = [p['acc_rms_m_s2'] for p in group]
            spans[lam] = (max(rms) - min(rms)) / float(np.mean(rms))
    worst = max(spans.values())
    text = ', '.join(f'{100 * v:.0f} % at lambda {lam:g}' for lam, v in spans.items())
    return Check(
        'B1',
        'backlash negligible for lambda < 3',
        worst <= 0.2,
        f'RMS span over b 0.02-0.25 mm: {text}',
        'span <= 20 %',
    )


def _b2(m: dict[str, Any]) -> Check:
    group = _backlash_groups(m)[3.0]
    b = np.array([p['half_backlash_mm'] for p in group])
    rms = np.array([p['acc_rms_m_s2'] for p in group])
    peak = float(b[int(np.argmax(rms))])
    plateau = rms[b >= 0.16]
    spread = float((plateau.max() - plateau.min()) / plateau.mean())
    bcr_above = max(
        (p['back_contact_ratio'] for p in group if p['half_backlash_mm'] > peak), default=0.0
    )
    ok = 0.13 <= peak <= 0.16 and spread <= 0.04 and bcr_above == 0
    return Check(
        'B2',
        'backlash peak at lambda 3',
        ok,
        f'peak at {peak:g} mm, plateau spread {100 * spread:.1f} % for b >= 0.16, '
        f'BCR above the peak {bcr_above:g}',
        'peak 0.13-0.16 mm, plateau +-2 %, no back-side contact above the peak',
    )


def _b3(m: dict[str, Any]) -> Check:
    group = _backlash_groups(m)[4.0]
    b = [p['half_backlash_mm'] for p in group]
    rms = [p['acc_rms_m_s2'] for p in group]
    rho = _spearman(b, rms)
    return Check(
        'B3',
        'RMS grows with backlash for lambda > 3',
        rho > 0.8 and rms[-1] > rms[0],
        f'Spearman {rho:.2f} at lambda 4 ({rms[0]:.0f} -> {rms[-1]:.0f} m/s^2)',
        'RMS(b) increasing: Spearman > 0.8',
    )


def _t4(m: dict[str, Any]) -> Check:
    rows = {p['fluctuation_factor']: p for p in m['fluctuation']}

    def ratios(p: dict[str, Any]) -> tuple[float, float]:
        h = p['acc_harmonics_m_s2']
        return h[1] / h[0], h[2] / h[0]

    base, imp = ratios(rows[0.0]), ratios(rows[3.0])
    ok = imp[0] > 1 and imp[1] > 1 and imp[0] > base[0]
    return Check(
        'T4',
        'impacts: 1st mesh harmonic small, 2nd and 3rd large',
        ok,
        f'HR2 {imp[0]:.2f}, HR3 {imp[1]:.2f} at lambda 3 (lambda 0: {base[0]:.2f}, {base[1]:.2f})',
        'HR2, HR3 > 1 and HR2 above the no-impact value',
    )


def _e1(r: dict[str, Any]) -> Check:
    long = r['long']
    fs = long['fs']
    mic = np.asarray(long['raw']['mic'])
    f, p = power_spectrum(mic - mic.mean(), fs, 'hann')
    noise_total = band_rms_from_power(f, p, 10.0, 0.45 * fs) ** 2
    mesh = float(mesh_harmonic_rms(f, p, 420.0, 35.0, 0.45 * fs) ** 2 / noise_total)
    acc = np.asarray(long['raw']['accel_x'])
    f, p = power_spectrum(acc - acc.mean(), fs, 'hann')
    total = band_rms_from_power(f, p, 10.0, 0.45 * fs) ** 2
    mid = float(band_rms_from_power(f, p, 3000.0, 8000.0) ** 2 / total)
    above = float(band_rms_from_power(f, p, 8500.0, 0.45 * fs) ** 2 / total)
    ok = mesh >= 0.5 and mid >= 0.2 and above <= 0.05
    return Check(
        'E1',
        '700 rpm: mesh harmonics lead the noise, vibration 3-8 kHz',
        ok,
        f'noise power in mesh harmonics {100 * mesh:.0f} %; vibration 3-8 kHz '
        f'{100 * mid:.0f} %, > 8.5 kHz {100 * above:.1f} %',
        'noise >= 50 % in mesh harmonics (+-f_p/2); vibration 3-8 kHz >= 20 %, '
        '> 8.5 kHz <= 5 % of its power',
    )


def _e2(r: dict[str, Any]) -> Check:
    long = r['long']
    fs = long['fs']
    freqs, amp = amplitude_spectrum(np.asarray(long['raw']['accel_x']), fs)
    worst = math.inf
    for n in (1, 2, 3):
        near = np.abs(freqs - n * 420.0) < 200
        floor = float(np.median(amp[near]))
        for k in (1, 2):
            worst = min(worst, line_amplitude(freqs, amp, n * 420.0 - k * 70.0) / floor)
    ok = worst >= 10.0
    return Check(
        'E2',
        'lower sidebands at 70 Hz spacing',
        ok,
        f'n f_m - k 70 Hz (n 1-3, k 1-2): weakest {20 * math.log10(worst):.0f} dB over the floor',
        '>= 20 dB over the local floor',
    )


def _e3(r: dict[str, Any]) -> Check:
    rows = r['sweep']
    n = [p['speed_rpm'] for p in rows]
    rho = {k: _spearman(n, [p['accel'][k] for p in rows]) for k in ('rms0', 'rms1', 'rms2')}
    dba = [p['dba'] for p in rows]
    corr1 = float(np.corrcoef(dba, [20 * math.log10(p['accel']['rms1']) for p in rows])[0, 1])
    corr2 = float(np.corrcoef(dba, [20 * math.log10(p['accel']['rms2']) for p in rows])[0, 1])
    s0 = linear_fit(n, [p['accel']['rms0'] for p in rows])['slope']
    s1 = linear_fit(n, [p['accel']['rms1'] for p in rows])['slope']
    ok = min(rho.values()) > 0.9 and corr1 > 0.95 and abs(s0 / s1 - 1) > 0.1
    return Check(
        'E3',
        'band levels rise with speed; noise follows rms1',
        ok,
        f'Spearman rms0/1/2 {rho["rms0"]:.2f}/{rho["rms1"]:.2f}/{rho["rms2"]:.2f}; '
        f'corr(L_A, rms1 dB) {corr1:.3f} (rms2: {corr2:.3f}); '
        f'slope rms0/rms1 {s0 / s1:.2f}',
        'Spearman > 0.9 each, corr > 0.95, slopes differ > 10 %',
    )


def _knee(x: FloatArray, y: FloatArray) -> float:
    """Return the breakpoint of the best two-segment continuous linear fit of y(x)."""
    best, where = math.inf, float('nan')
    for c in x[2:-2]:
        basis = np.column_stack([np.ones_like(x), x, np.maximum(x - c, 0)])
        coef, *_ = np.linalg.lstsq(basis, y, rcond=None)
        err = float(np.sum((basis @ coef - y) ** 2))
        if err < best:
            best, where = err, float(c)
    return where


def _e4(r: dict[str, Any]) -> Check:
    rows = r['sweep']
    n = np.array([p['speed_rpm'] for p in rows])
    rms2 = np.array([p['accel']['rms2'] for p in rows])
    knee = _knee(n, rms2)
    ripple = {p['speed_rpm']: p['speed_ripple_rpm'] for p in rows}
    growth = ripple[3000.0] / ripple[2000.0]
    ok = abs(knee - 2500) <= 100 and growth >= 2
    return Check(
        'E4',
        'rms2 knee at 2500 rpm, speed fluctuation grows',
        ok,
        f'knee at {knee:.0f} rpm; speed ripple at f_p {ripple[2000.0]:.2f} -> '
        f'{ripple[3000.0]:.2f} rpm (2000 -> 3000)',
        'knee 2500 +-100 rpm; ripple x2 or more',
    )


def _e5(r: dict[str, Any]) -> Check:
    rows = {p['speed_rpm']: p for p in r['sweep']}
    low, high = rows[700.0]['dba'], rows[3000.0]['dba']
    ok = abs(low - 73) <= 2 and abs(high - 97) <= 2
    return Check(
        'E5',
        'noise level 73 -> 97 dBA',
        ok,
        f'{low:.1f} dBA at 700 rpm, {high:.1f} dBA at 3000 rpm',
        '73 +-2 and 97 +-2 dBA',
    )


SHAFT_TEETH = {'input': 36, 'idle': 31, 'output': 24}


def _t1(r: dict[str, Any]) -> Check:
    tsa = {k: order_spectrum(np.asarray(v)) for k, v in r['long']['tsa']['mic'].items()}
    mesh_ok = []
    for shaft, spec in tsa.items():
        z = SHAFT_TEETH[shaft]
        floor = float(np.median(spec[1:100]))
        mesh_ok.append(spec[z] >= 10 * floor)
    pump_in = tsa['input'][6]
    pump_out = tsa['output'][4]
    idle = max(tsa['idle'][5], tsa['idle'][6])
    rejection = 20 * math.log10(idle / pump_in)
    floor_in = float(np.median(tsa['input'][1:100]))
    ok = all(mesh_ok) and pump_in > 3 * floor_in and pump_out > 3 * floor_in and rejection <= -20
    return Check(
        'T1',
        'noise TSA per shaft: 420 Hz in all, 70 Hz not in the idler',
        ok,
        f'mesh line in {sum(mesh_ok)}/3 TSAs; 70 Hz in idler TSA {rejection:.0f} dB '
        're input '
        f'({r["long"]["n_averages"]["idle"]} averages)',
        'mesh order >= 10 x floor in each; 70 Hz <= -20 dB in the idler TSA',
    )


def _tsa_envelope_orders(tsa: FloatArray) -> FloatArray:
    """Return the order spectrum of the Hilbert envelope of a one-revolution TSA."""
    return order_spectrum(envelope(tsa - tsa.mean(), fs=1.0))  # fs unused without a band


def _t2(r: dict[str, Any]) -> Check:
    env = _tsa_envelope_orders(np.asarray(r['long']['tsa']['mic']['input']))
    floor = float(np.median(env[1:120]))
    lines = [env[6 * k] / floor for k in range(1, 6)]
    ok = min(lines) >= 3
    return Check(
        'T2',
        'envelope of the input TSA: lines at 70 k Hz',
        ok,
        'k = 1-5: ' + ', '.join(f'{v:.1f}' for v in lines) + ' x floor',
        'each >= 3 x floor',
    )


def _once_per_rev(tsa: FloatArray) -> float:
    """Return the first order of the TSA's envelope over its mean: one burst per revolution."""
    env = _tsa_envelope_orders(tsa)
    return float(env[1] / env[0])


def _t3(r: dict[str, Any]) -> Check:
    tsa = r['long']['tsa']['accel_x']
    burst = {s: _once_per_rev(np.asarray(v)) for s, v in tsa.items()}
    others = max(burst['idle'], burst['output'])
    # The study's finding is the selectivity (on the input shaft, absent on the others); the
    # absolute floor only rules out "nothing anywhere".
    ok = burst['input'] >= 0.02 and others <= burst['input'] / 10
    return Check(
        'T3',
        'vibration TSA: one burst per input revolution',
        ok,
        'once-per-rev envelope modulation ' + ', '.join(f'{s} {v:.3f}' for s, v in burst.items()),
        'input >= 0.02; idle and output <= 1/10 of it',
    )


MODEL_ITEMS: tuple[Callable[[dict[str, Any]], Check], ...] = (
    _k1,
    _k2,
    _d1,
    _d2,
    _d3,
    _d4,
    _d5,
    _f1,
    _f2,
    _b1,
    _b2,
    _b3,
    _t4,
)
RIG_ITEMS: tuple[Callable[[dict[str, Any]], Check], ...] = (_e1, _e2, _e3, _e4, _e5, _t1, _t2, _t3)
ORDER = (
    'K1',
    'K2',
    'D1',
    'D2',
    'D3',
    'D4',
    'D5',
    'F1',
    'F2',
    'B1',
    'B2',
    'B3',
    'E1',
    'E2',
    'E3',
    'E4',
    'E5',
    'T1',
    'T2',
    'T3',
    'T4',
)


def evaluate(model: dict[str, Any], rig: dict[str, Any]) -> list[Check]:
    """Return the 21 checks, in the spec's order."""
    checks = [f(model) for f in MODEL_ITEMS] + [f(rig) for f in RIG_ITEMS]
    return sorted(checks, key=lambda c: ORDER.index(c.id))


def run_checklist(
    out: Path, jobs: int = 2, progress: Callable[[str], None] | None = None
) -> dict[str, Any]:
    """Run every measurement and write ``checklist.json`` into ``out``; return the document.

    The document holds the checks (``line`` is what the CLI prints), the score, the model
    parameters and scenario used, and the curves behind the figure: the model's speed and
    fluctuation sweeps and the rig's band levels and noise level against speed.
    """
    start = time.monotonic()
    say = progress or (lambda text: None)
    say('checklist: model sweeps (speed, fluctuation, backlash) ...')
    model = model_measurements(jobs)
    say(f'checklist: rig runs ({STUDY_RIG}, {len(RIG_SPEEDS_RPM)} speeds + 700 rpm TSA) ...')
    rig = rig_measurements(jobs)
    checks = evaluate(model, rig)
    document = {
        'schema_version': SCHEMA_VERSION,
        'score': sum(c.passed for c in checks),
        'items': len(checks),
        'checks': [{**asdict(c), 'line': c.line()} for c in checks],
        'model_parameters': ModelParams.from_mapping().as_dict(),
        'rig_scenario': STUDY_RIG,
        'curves': {
            'model_speed': [
                {k: p[k] for k in ('input_speed_rpm', 'acc_rms_m_s2', 'contact_loss_ratio')}
                for p in model['speed']
            ],
            'model_fluctuation': [
                {k: p[k] for k in ('fluctuation_factor', 'acc_rms_m_s2', 'contact_loss_ratio')}
                for p in model['fluctuation']
            ],
            'rig_speed': [
                {'speed_rpm': p['speed_rpm'], 'dba': p['dba'], **p['accel']} for p in rig['sweep']
            ],
        },
        'wall_time_s': time.monotonic() - start,
    }
    out.mkdir(parents=True, exist_ok=True)
    (out / 'checklist.json').write_text(json.dumps(document, indent=2) + '\n')
    return document


def plot_checklist(document: dict[str, Any], out: Path) -> Path:
    """Write ``checklist.png``: model RMS against speed and lambda, rig levels and dBA."""
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    curves = document['curves']
    fig, axes = plt.subplots(2, 2, figsize=(12, 8))
    speed = curves['model_speed']
    n = [p['input_speed_rpm'] for p in speed]
    axes[0, 0].plot(n, [p['acc_rms_m_s2'] for p in speed], 'k-')
    axes[0, 0].scatter(
        n,
        [p['acc_rms_m_s2'] for p in speed],
        c=['tab:orange' if p['contact_loss_ratio'] > 0 else 'tab:green' for p in speed],
        zorder=3,
    )
    axes[0, 0].set(
        xlabel='input speed (rpm)',
        ylabel='RMS a12 (m/s^2)',
        title='model, lambda 0 (orange: contact loss)',
    )
    fl = curves['model_fluctuation']
    axes[0, 1].plot([p['fluctuation_factor'] for p in fl], [p['acc_rms_m_s2'] for p in fl], 'o-')
    axes[0, 1].set(
        xlabel='fluctuation factor lambda', ylabel='RMS a12 (m/s^2)', title='model, 700 rpm'
    )
    rig = curves['rig_speed']
    n = [p['speed_rpm'] for p in rig]
    for band in ('rms0', 'rms1', 'rms2'):
        axes[1, 0].semilogy(n, [p[band] for p in rig], 'o-', label=band)
    axes[1, 0].set(
        xlabel='input speed (rpm)',
        ylabel='accel_x (m/s^2)',
        title=f'rig ({document["rig_scenario"]}): band levels',
    )
    axes[1, 0].legend()
    axes[1, 1].plot(n, [p['dba'] for p in rig], 'o-')
    axes[1, 1].axhspan(71, 75, xmin=0, xmax=0.1, color='tab:green', alpha=0.3)
    axes[1, 1].set(xlabel='input speed (rpm)', ylabel='L_A (dBA)', title='rig: noise level')
    fig.suptitle(f'study checklist: {document["score"]}/{document["items"]} PASS')
    fig.tight_layout()
    path = out / 'checklist.png'
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def findings_table(document: dict[str, Any]) -> str:
    """Return the findings table of docs/study.md (markdown) from a ``checklist.json``."""
    rows = ['| # | check | result | measured | expected |', '|---|---|---|---|---|']
    for c in document['checks']:
        result = 'PASS' if c['passed'] else '**FAIL**'
        rows.append(f'| {c["id"]} | {c["title"]} | {result} | {c["measured"]} | {c["expected"]} |')
    rows.append(f'\nScore: **{document["score"]} / {document["items"]}**.')
    return '\n'.join(rows)
