"""Detection on data sim_rig did not make: confusion matrix and alert delays.

Run: ``.venv/bin/python bench/bench_detection.py [--quick] [--seed-offset N] [--fs HZ]
[--no-sim-rig]``. Writes the labelled cases of
``test/corpus.py`` (a second, deliberately simple generator: constant speeds 700-3000 rpm
and ramps, sensor gains 0.01-100, several seeds, two gear trains, 25.6 and 51.2 kHz) and
the four sim_rig scenarios as contract bags, replays each with the default parameters and
judges the alerts: right when every expected alert starts within [-0.5, +3] s of the fault's
onset and no other alert rises.
"""

from __future__ import annotations

import gerotor_ros  # noqa: F401  (first: one BLAS thread per process, set before numpy loads)

import argparse
import dataclasses
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / 'test'))
from corpus import CLASSES, corpus, judge, write_case  # noqa: E402

from gerotor_ros.bag.replay import replay_bag  # noqa: E402


def sim_rig_cases(tmp: Path) -> list[tuple[str, Path, dict[str, float]]]:
    """Record the four scenarios offline (the rig model, no ROS): (name, bag, onsets)."""
    from gerotor_ros.core.params import load_params_file
    from gerotor_ros.core.rig.simulated import build_rig
    from gerotor_ros.core.rig.config import SIM_RIG_SPECS as SPECS
    from gerotor_ros.paths import config_dir, scenario_file

    from bagtools import write_rig_bag

    out = []
    # Expected alerts with their onsets (s). The model loses tooth contact at 2000 rpm with
    # the cavitation scenario's torque fluctuation (lambda 0.5: contact-loss ratio 0.14,
    # single-sided impacts, `gerotor model run --speed-rpm 2000 --fluctuation-factor 0.5`),
    # so that scenario has backlash impacts from the start and cavitation from 7.5 s.
    scenarios = {
        'healthy_700': ({}, 6.0),
        'backlash_impacts': ({'gerotor/backlash_impact': 0.0}, 6.0),
        'cavitation_onset': ({'gerotor/cavitation': 7.5, 'gerotor/backlash_impact': 0.0}, 11.0),
        'runup_700_3000': ({}, 12.0),
    }
    for name, (expected, seconds) in scenarios.items():
        values = load_params_file(config_dir() / 'sim_rig.yaml', 'sim_rig')
        values.update(load_params_file(scenario_file(name), 'sim_rig'))
        rig = build_rig(SPECS.validate(values))
        bag = tmp / name
        write_rig_bag(rig, seconds, bag)
        out.append((name, bag, expected))
    return out


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument('--quick', action='store_true', help='a third of the corpus')
    parser.add_argument('--no-sim-rig', action='store_true', help='skip the sim_rig scenarios')
    parser.add_argument(
        '--seed-offset', type=int, default=0, help='re-seed every case (new noise and bursts)'
    )
    parser.add_argument('--fs', type=float, help='write every case at this sample rate (Hz)')
    args = parser.parse_args()
    tmp = Path(tempfile.mkdtemp())
    start = time.monotonic()
    rows = []  # (label, right, delays, reason, name)
    for case in corpus(args.quick):
        changes: dict = {'seed': case.seed + args.seed_offset}
        if args.fs:
            changes['fs'] = args.fs
        case = dataclasses.replace(case, **changes)
        bag = write_case(case, tmp / case.name)
        result, _ = replay_bag(bag)
        right, delays, reason = judge(case, result.alerts)
        rows.append((case.label, right, delays, reason, case.name))
        shutil.rmtree(bag)
    if not args.no_sim_rig:
        for name, bag, expected in sim_rig_cases(tmp):
            result, _ = replay_bag(bag)
            first: dict[str, float] = {}
            for a in result.alerts:
                first.setdefault(a['name'], a['start_s'])
            wrong = [f'{n} missing' for n in expected if n not in first]
            wrong += [
                f'{n} at {first[n]:.2f} s'
                for n, onset in expected.items()
                if n in first and not -0.5 <= first[n] - onset <= 3.0
            ]
            wrong += [f'false {n} at {first[n]:.2f} s' for n in set(first) - set(expected)]
            delays = {n: first[n] - onset for n, onset in expected.items() if n in first}
            rows.append(('sim_rig', not wrong, delays, '; '.join(wrong), name))
    print(f'{len(rows)} cases in {time.monotonic() - start:.0f} s\n')
    print('| class | cases | right | wrong |')
    print('|---|---|---|---|')
    for label in (*CLASSES, 'sim_rig'):
        mine = [r for r in rows if r[0] == label]
        if mine:
            print(
                f'| {label} | {len(mine)} | {sum(r[1] for r in mine)} | {sum(not r[1] for r in mine)} |'
            )
    # Confusion: which alerts rose per class (cases in which each name rose at all).
    names = ['gerotor/cavitation', 'gerotor/backlash_impact', 'gerotor/sensor/accel_x']
    print('\nalerts raised (cases) per class:\n')
    print('| class | ' + ' | '.join(n.split('/', 1)[1] for n in names) + ' |')
    print('|---|' + '---|' * len(names))
    for label in CLASSES:
        mine = [r for r in rows if r[0] == label]
        counts = []
        for n in names:
            counts.append(sum(1 for r in mine if n in r[2] or (f'false {n}' in r[3])))
        print(f'| {label} | ' + ' | '.join(str(c) for c in counts) + ' |')
    delays = [d for r in rows for d in r[2].values()]
    if delays:
        q = np.percentile(delays, [0, 50, 90, 100])
        print(
            f'\nalert delays after onset: min {q[0]:.2f} s, median {q[1]:.2f} s, '
            f'90 % {q[2]:.2f} s, max {q[3]:.2f} s ({len(delays)} alerts)'
        )
    wrong = [r for r in rows if not r[1]]
    print(f'\nright: {len(rows) - len(wrong)} of {len(rows)}')
    for r in wrong:
        print(f'  WRONG {r[4]}: {r[3]}')
    shutil.rmtree(tmp)


if __name__ == '__main__':
    main()
