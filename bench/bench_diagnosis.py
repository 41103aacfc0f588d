"""Accuracy and speed of the diagnosis (fluctuation factor, margin to rattle) on known truth.

Run: ``.venv/bin/python bench/bench_diagnosis.py [--quick] [--seconds S] [--jobs N]``.

Each case is a sim_rig recording (model, sensor chain, cavitation-free bursts off, encoder
at 500 Hz) with a fluctuation factor lambda the diagnosis must find, and a tooth-error
scale, housing mass and microphone gain it is not told; the diagnosis sees only the
recording and the rig's model with those unknowns reset. A case passes when
|estimate - truth| <= max(0.3, 15 % of truth); the interval should cover the truth in at
least 90 % of the cases. Healthy cases (lambda below the true critical factor) must get a
positive margin and the predicted regime ``none``.
"""

from __future__ import annotations

import gerotor_ros  # noqa: F401  (first: one BLAS thread per process, set before numpy loads)

import argparse
import json
import sys
import time
from pathlib import Path

from gerotor_ros.core.model.critical import critical_fluctuation_factors
from gerotor_ros.core.diagnosis.verdict import diagnose
from gerotor_ros.core.model.params import ModelParams
from gerotor_ros.cache import grid_store
from gerotor_ros.study.rig_runs import diagnosis_recording
from gerotor_ros.core.rig.config import SIM_RIG_SPECS

HIDDEN = (
    # (ste_scale, housing_mass_kg, mic_gain_pa_per_m_s2): what the fit is not told; the
    # ste_scale values lie between the fit's grid points on purpose.
    (0.7, 4.0, 0.0082),
    (1.5, 2.5, 0.02),
    (2.4, 6.0, 0.004),
    (0.4, 3.0, 0.012),
)
"""Tooth-error scale, housing mass and microphone gain per case, cycled."""

LAMBDAS = (0.5, 1.5, 2.5, 4.0)
SPEEDS = (700.0, 2000.0)
HEALTHY = ((700.0, 0.0, 0.5), (700.0, 0.25, 1.0), (700.0, 0.5, 0.5), (1000.0, 0.3, 0.5))
"""(rpm, lambda, ste_scale) of recordings whose true lambda is below the critical one."""


def tolerance(truth: float) -> float:
    """Return the accuracy the issue asks for: max(0.3, 15 % of the truth)."""
    return max(0.3, 0.15 * truth)


ROBUSTNESS = (
    # (label, sim_rig overrides, recording options): what the accuracy matrix does not vary.
    ('cavitation bursts on', {'cavitation_enabled': True, 'cavitation_onset_rpm': 600.0}, {}),
    ('encoder at 1 kHz', {'encoder_rate_hz': 1000.0}, {}),
    ('encoder at 200 Hz', {'encoder_rate_hz': 200.0}, {}),
    (
        'harmonic5 ripple, motor drive',
        {'model.drag_waveform': 'harmonic5', 'model.drive_mode': 'motor'},
        {},
    ),  # fmt: skip
    ('accelerometer y only', {'channels': ['accel_y', 'tach']}, {}),
    ('25.6 kHz', {'sample_rate_hz': 25600.0}, {}),
    ('no encoder (tach only)', {}, {'encoder': False}),
)
"""Variations of the recording the fit was not built on, each at 700 and 2000 rpm."""


def run_case(rpm: float, lam: float, ste: float, mass: float, mic: float, seed: int,
             seconds: float, jobs: int, overrides: dict | None = None,
             encoder: bool = True) -> dict:  # fmt: skip
    """Record one case and diagnose it; return truth, answer and timings."""
    values = SIM_RIG_SPECS.validate({
        'input_speed_rpm': rpm, 'seed': seed, 'housing_mass_kg': mass,
        'mic_gain_pa_per_m_s2': mic, 'model.fluctuation_factor': lam, 'model.ste_scale': ste,
        **(overrides or {}),
    })  # fmt: skip
    t0 = time.perf_counter()
    recorder = diagnosis_recording(values, seconds, encoder=encoder)
    t1 = time.perf_counter()
    # The user's model of the rig: what the bag's daq/info says (unknowns reset inside).
    d = diagnose(
        recorder,
        ModelParams.from_mapping(recorder.info.extra['model']),
        jobs=jobs,
        store=grid_store(),
    )
    t2 = time.perf_counter()
    ff = d['fluctuation_factor']
    return {
        'rpm': rpm, 'lambda': lam, 'ste_scale': ste, 'housing_mass_kg': mass, 'seed': seed,
        'estimate': ff['estimate'], 'low': ff['low'], 'high': ff['high'],
        'ste_fitted': d['ste_scale'], 'margin': d['margin'], 'critical': d['critical_fluctuation_factor'],
        'regime': d['impact_regime_predicted'],
        'ok': abs(ff['estimate'] - lam) <= tolerance(lam),
        'covered': ff['low'] <= lam <= ff['high'],
        'record_s': t1 - t0, 'diagnose_s': t2 - t1,
    }  # fmt: skip


def time_bag(seconds: float, jobs: int) -> None:
    """Time ``gerotor replay --diagnose`` of a sim_rig bag with encoder, with no cached grid."""
    import os
    import tempfile

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / 'test'))
    from bagtools import write_rig_bag

    from gerotor_ros.bag.report import replay_and_report
    from gerotor_ros.core.rig.simulated import build_rig
    from gerotor_ros.core.monitoring.config import MonitoringParams

    values = SIM_RIG_SPECS.validate({'input_speed_rpm': 700.0, 'model.fluctuation_factor': 1.5,
                                     'model.ste_scale': 0.7, 'seed': 11})  # fmt: skip
    with tempfile.TemporaryDirectory() as tmp:
        os.environ['GEROTOR_CACHE_DIR'] = str(Path(tmp) / 'cache')  # a cold start
        bag = write_rig_bag(build_rig(values), seconds, Path(tmp) / 'bag', 0.5, 500.0)
        t0 = time.perf_counter()
        replay_and_report(bag, Path(tmp) / 'plain', MonitoringParams(), 0.0, jobs)
        t1 = time.perf_counter()
        doc, _, _ = replay_and_report(bag, Path(tmp) / 'diag', MonitoringParams(), 0.0, jobs,
                                      diagnose=True)  # fmt: skip
        t2 = time.perf_counter()
        os.environ['GEROTOR_CACHE_DIR'] = tempfile.mkdtemp(prefix='gerotor_grid_')
    ff = doc['diagnosis']['fluctuation_factor']
    print(f'{seconds:g} s bag (700 rpm, lambda 1.5): replay {t1 - t0:.1f} s, replay --diagnose '
          f'{t2 - t1:.1f} s (diagnosis {t2 - t1 - (t1 - t0):.1f} s, cold model grid, {jobs} jobs); '
          f'lambda {ff["estimate"]:.2f} [{ff["low"]:.2f}, {ff["high"]:.2f}]', flush=True)  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    """Run the accuracy matrix and the healthy cases; print a table and a summary."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--quick', action='store_true', help='one seed, fewer cases')
    ap.add_argument('--seconds', type=float, default=8.0, help='recorded seconds per case')
    ap.add_argument('--jobs', type=int, default=2)
    ap.add_argument('--json', type=Path, help='write the cases to this file')
    ap.add_argument('--bag-seconds', type=float, default=60.0,
                    help='length of the bag whose replay --diagnose is timed (0 = skip)')  # fmt: skip
    args = ap.parse_args(argv)
    # A cold grid cache of its own: the timings include the model grids, as on a new rig.
    import os
    import tempfile

    os.environ['GEROTOR_CACHE_DIR'] = tempfile.mkdtemp(prefix='gerotor_grid_')
    if args.bag_seconds > 0:
        time_bag(args.bag_seconds, args.jobs)
    seeds = (1,) if args.quick else (1, 2, 3)
    cases = []
    k = 0
    for rpm in SPEEDS:
        for lam in LAMBDAS:
            for seed in seeds:
                ste, mass, mic = HIDDEN[k % len(HIDDEN)]
                k += 1
                r = run_case(rpm, lam, ste, mass, mic, seed, args.seconds, args.jobs)
                cases.append(r)
                print(f'{rpm:6.0f} rpm lambda {lam:4.2f} ste {ste:4.2f} M {mass:3.1f} seed {seed}: '
                      f'{r["estimate"]:5.2f} [{r["low"]:5.2f}, {r["high"]:5.2f}] '
                      f'ste~{r["ste_fitted"]:4.2f} {"ok " if r["ok"] else "BAD"} '
                      f'{"covered" if r["covered"] else "MISSED "} {r["diagnose_s"]:5.1f} s',
                      flush=True)  # fmt: skip
    healthy = []
    for rpm, lam, ste in HEALTHY[: 2 if args.quick else None]:
        r = run_case(rpm, lam, ste, 4.0, 0.0082, 3, args.seconds, args.jobs)
        truth = critical_fluctuation_factors(ModelParams.from_mapping(ste_scale=ste), rpm)
        r['true_critical'] = truth.contact_loss
        r['healthy_ok'] = (r['margin']['estimate'] or 0) > 0 and r['regime'] == 'none'
        healthy.append(r)
        print(f'healthy {rpm:6.0f} rpm lambda {lam:4.2f} (critical {truth.contact_loss}): '
              f'margin {r["margin"]["estimate"]} regime {r["regime"]} '
              f'{"ok" if r["healthy_ok"] else "BAD"}', flush=True)  # fmt: skip
    robust = []
    if not args.quick:
        for label, overrides, options in ROBUSTNESS:
            for rpm, lam, (ste, mass, mic) in ((700.0, 1.5, HIDDEN[0]), (2000.0, 2.5, HIDDEN[1])):
                r = run_case(rpm, lam, ste, mass, mic, 4, args.seconds, args.jobs, overrides,
                             **options)  # fmt: skip
                r['variation'] = label
                robust.append(r)
                print(f'{label:32s} {rpm:6.0f} rpm lambda {lam:4.2f}: {r["estimate"]:5.2f} '
                      f'[{r["low"]:5.2f}, {r["high"]:5.2f}] {"ok " if r["ok"] else "BAD"} '
                      f'{"covered" if r["covered"] else "MISSED "}', flush=True)  # fmt: skip
        print(
            f'robustness: {sum(r["ok"] for r in robust)}/{len(robust)} within tolerance, '
            f'{sum(r["covered"] for r in robust)}/{len(robust)} covered'
        )
    n = len(cases)
    ok = sum(c['ok'] for c in cases)
    covered = sum(c['covered'] for c in cases)
    first = cases[0]['diagnose_s']
    later = sorted(c['diagnose_s'] for c in cases[1:])
    print(
        f'accuracy: {ok}/{n} within max(0.3, 15 %); interval coverage {covered}/{n} '
        f'({100 * covered / n:.0f} %); healthy {sum(h["healthy_ok"] for h in healthy)}/'
        f'{len(healthy)}'
    )
    print(
        f'diagnosis time: first case {first:.1f} s (model grid + process start), '
        f'median later {later[len(later) // 2]:.1f} s ({args.seconds:g} s recordings)'
    )
    if args.json:
        document = {'cases': cases, 'healthy': healthy, 'robustness': robust}
        args.json.write_text(json.dumps(document, indent=1))
    return 0 if ok == n and covered >= 0.9 * n and all(h['healthy_ok'] for h in healthy) else 1


if __name__ == '__main__':
    sys.exit(main())
