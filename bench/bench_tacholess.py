"""Tacholess speed and angle against the tach of the same recording.

Run: ``.venv/bin/python bench/bench_tacholess.py``. Each sim_rig scenario (and a few cases of
the independent generator of ``test/corpus.py``) runs through the monitoring pipeline twice:
with its tach channel, and with the tach removed (``angle_source: auto`` then tracks the
mesh line). Printed: the share of windows where the line stood out, the largest and median
speed error over the common frames, and the ratio of the TSA mesh harmonics of the input
shaft (last record) to the tach-based ones.
"""

from __future__ import annotations

import gerotor_ros  # noqa: F401  (first: one BLAS thread per process, set before numpy loads)

import dataclasses
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / 'test'))
from corpus import Case, generate  # noqa: E402

from gerotor_ros.core.monitoring.pipeline import MonitoringPipeline  # noqa: E402
from gerotor_ros.core.params import load_params_file  # noqa: E402
from gerotor_ros.core.stream import ChannelInfo, StreamInfo  # noqa: E402
from gerotor_ros.paths import config_dir, scenario_file  # noqa: E402


def compare(name: str, info: StreamInfo, blocks) -> None:
    keep = [i for i, c in enumerate(info.channels) if c.name != 'tach']
    bare = dataclasses.replace(info, channels=tuple(info.channels[i] for i in keep))
    a, b = MonitoringPipeline(keep_frames=True), MonitoringPipeline(keep_frames=True)
    a.add_info(info)
    b.add_info(bare)
    for stamp, block in blocks:
        a.add_block(stamp, info.channel_names, block)
        b.add_block(stamp, bare.channel_names, np.ascontiguousarray(block[:, keep]))
    ra, rb = a.finish(), b.finish()
    speeds = dict(ra.speeds)
    errors = np.array([abs(r / speeds[t] - 1) for t, r in rb.speeds if t in speeds])
    ta, tb = ra.channels['accel_x'].tsa.get('input'), rb.channels['accel_x'].tsa.get('input')
    harmonics = (
        ' '.join(f'{tb.values[k] / ta.values[k]:.3f}' for k in ('mesh_h1', 'mesh_h2', 'mesh_h3'))
        if ta and tb
        else '-'
    )
    rpm = [s for _, s in ra.speeds]
    print(
        f'| {name} | {min(rpm):.0f}-{max(rpm):.0f} | {rb.angle.get("tracked_fraction", float("nan")):.2f} | '
        f'{len(errors)} | {100 * np.median(errors):.3f} % | {100 * errors.max():.3f} % | {harmonics} |'
    )


def rig_blocks(scenario: str, seconds: float):
    from gerotor_ros.core.rig.simulated import build_rig
    from gerotor_ros.core.rig.config import SIM_RIG_SPECS as SPECS

    values = load_params_file(config_dir() / 'sim_rig.yaml', 'sim_rig')
    values.update(load_params_file(scenario_file(scenario), 'sim_rig'))
    rig = build_rig(SPECS.validate(values))
    info = rig.stream_info()

    def blocks():
        for _ in range(int(seconds * info.sample_rate_hz / info.block_size)):
            stamp = round(rig.next_index * 1e9 / info.sample_rate_hz)
            yield stamp, np.asarray(rig.next_block().samples, dtype='<f4')

    return info, blocks()


def corpus_blocks(case: Case):
    names, samples = generate(case)
    info = StreamInfo(
        case.fs,
        case.block,
        (ChannelInfo('accel_x', 'm/s^2'), ChannelInfo('tach', 'V')),
        'file',
        {'gear_teeth': list(case.teeth), 'rotor_lobes': case.lobes},
    )
    return info, (
        (round(k * 1e9 / case.fs), samples[k : k + case.block])
        for k in range(0, samples.shape[0], case.block)
    )


def main() -> None:
    print(
        '| recording | rpm | line clear | frames | median speed error | max speed error | TSA h1 h2 h3 / tach |'
    )
    print('|---|---|---|---|---|---|---|')
    for scenario, seconds in (
        ('healthy_700', 8.0),
        ('backlash_impacts', 8.0),
        ('cavitation_onset', 11.0),
        ('runup_700_3000', 32.0),
    ):
        compare(f'sim_rig {scenario}', *rig_blocks(scenario, seconds))
    for case in (
        Case('healthy', 1500.0, seed=1),
        Case('backlash', 2200.0, seed=2),
        Case('cavitation', 2800.0, seed=3),
        Case('healthy', 2000.0, seed=4, teeth=(29, 35, 22), lobes=5, fs=25600.0),
        Case('healthy', 1200.0, 2400.0, seconds=10.0, seed=5),
    ):
        compare(f'corpus {case.name}', *corpus_blocks(case))


if __name__ == '__main__':
    main()
