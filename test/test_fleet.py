"""gerotor fleet: the per-window table against the frames, bag discovery, fingerprints, pump
ids, incremental reruns, a failing bag, and a real scheduler with two worker processes of
which one is killed in the middle."""

from __future__ import annotations

import json
import math
import os
import shutil
import signal
import subprocess
import time
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
from conftest import BIN
from corpus import Case, write_case
from distributed import Client

from gerotor_ros.bag.errors import BagError
from gerotor_ros.bag.replay import replay_bag
from gerotor_ros.core.monitoring.config import MonitoringParams
from gerotor_ros.fleet.bags import find_bags, fingerprint, identify
from gerotor_ros.fleet.page import pump_drift
from gerotor_ros.fleet.table import COLUMNS, window_rows

WINDOW_S = 2.0


def _fleet(*args, cwd):
    return subprocess.run(
        [str(BIN / 'gerotor'), 'fleet', *map(str, args)],
        capture_output=True, text=True, cwd=cwd, timeout=600,
    )  # fmt: skip


def _expected_windows(seconds: float) -> int:
    return math.ceil(seconds / WINDOW_S - 1e-9)


def test_window_rows_are_the_frames_summarised_per_window(tmp_path):
    bag = write_case(Case('cavitation', 1500, seconds=7.0, onset_s=3.0, seed=3), tmp_path / 'b')
    result, _ = replay_bag(bag, keep_frames=True, window_s=WINDOW_S)
    rows = window_rows(result, MonitoringParams(), {'bag': str(bag), 'bag_key': 'k',
                                                   'pump_id': 'p', 'rig_id': ''})  # fmt: skip
    assert [r['window'] for r in rows] == list(range(_expected_windows(result.duration_s)))
    assert {name for name, _, _ in COLUMNS} <= set(rows[0])

    def in_window(records, k):
        t0 = result.t0_ns
        return [v for c, s, v in records if c == 'accel_x' and (s - t0) * 1e-9 // WINDOW_S == k]

    for row in rows:
        frames = in_window(result.frames, row['window'])
        bands = in_window(result.band_frames, row['window'])
        assert row['frames'] == len(frames)
        # Independent of the running sums: numpy over the kept frames.
        assert row['rms1'] == pytest.approx(np.sqrt(np.mean([b['rms1'] ** 2 for b in bands])))
        assert row['kurtosis'] == pytest.approx(np.mean([f['kurtosis'] for f in frames]))
        index = [f['hf_cavitation_index'] for f in frames]
        assert row['cavitation_index'] == pytest.approx(np.mean(index))
        assert row['cavitation_index_max'] == pytest.approx(max(index))
        assert row['speed_rpm'] == pytest.approx(1500, rel=2e-3)
        assert row['start_time'] == result.t0_ns + round(row['start_s'] * 1e9)
    (alert,) = [a for a in result.alerts if a['name'] == 'gerotor/cavitation'][:1]
    first = int(alert['start_s'] // WINDOW_S)
    assert rows[first]['alerts'] >= 1 and 'gerotor/cavitation' in rows[first]['alert_names']
    assert all(r['cavitation_level'] == 'OK' for r in rows[:first])
    assert all(r['cavitation_level'] != 'OK' for r in rows[first:])
    assert sum(r['alerts'] for r in rows) == len(result.alerts)


def test_bags_are_found_by_directory_glob_and_recursion_split_parts_belong_to_their_bag(
    tmp_path,
):
    fleet = tmp_path / 'fleet'
    for name in ('rig1/pumpA', 'rig1/pumpB', 'rig2/pumpC'):
        write_case(Case('healthy', 1000, seconds=1.0), fleet / name)
    # A later part of a split pumpA recording, as the recorder writes it.
    shutil.copytree(fleet / 'rig1/pumpA', fleet / 'rig1/pumpA_1')
    (fleet / 'notes').mkdir()
    # A part still being written (recorder running or killed) belongs to its bag.
    unfinished = fleet / 'rig2/pumpC/.writing/pumpC_1'
    unfinished.mkdir(parents=True)
    shutil.copy(next((fleet / 'rig2/pumpC').glob('*.mcap')), unfinished / 'pumpC_1.mcap')
    found = find_bags([str(fleet)], recursive=True)
    assert [p.relative_to(fleet).as_posix() for p in found] == [
        'rig1/pumpA', 'rig1/pumpB', 'rig2/pumpC',
    ]  # fmt: skip
    assert find_bags([str(fleet / 'rig1' / 'pump*')]) == found[:2]
    assert find_bags([str(fleet / 'rig1/pumpA'), str(fleet / 'rig1/pumpA')]) == found[:1]
    with pytest.raises(BagError, match='--recursive'):
        find_bags([str(fleet)])
    with pytest.raises(BagError, match='no such'):
        find_bags([str(tmp_path / 'missing')])
    with pytest.raises(BagError, match='no bag'):
        find_bags([str(fleet / 'notes')], recursive=True)


def test_the_fingerprint_follows_the_content_not_the_place_or_the_clock(tmp_path):
    bag = write_case(Case('healthy', 1000, seconds=1.0), tmp_path / 'a')
    key = fingerprint(bag)
    shutil.copytree(bag, tmp_path / 'elsewhere' / 'a')
    assert fingerprint(tmp_path / 'elsewhere' / 'a') == key
    for f in bag.iterdir():
        os.utime(f, (0, 0))
    assert fingerprint(bag) == key
    other = write_case(Case('healthy', 1000, seconds=1.0, seed=1), tmp_path / 'b')
    assert fingerprint(other) != key
    storage = next(bag.glob('*.mcap'))
    with storage.open('ab') as f:
        f.write(b'\0')
    assert fingerprint(bag) != key


def test_pump_ids_come_from_the_pattern_the_metadata_the_stream_or_the_name(tmp_path):
    bag = write_case(Case('healthy', 1000, seconds=1.0), tmp_path / 'rig7' / 'P12_run3')
    assert identify(bag, r'rig(?P<rig>\d+)/P(?P<pump>\d+)', {}) == {'pump_id': '12', 'rig_id': '7'}
    assert identify(bag, r'P(\d+)_', {})['pump_id'] == '12'
    assert identify(bag, '', {'pump_id': 'S-44', 'rig_id': 'R2'}) == {
        'pump_id': 'S-44', 'rig_id': 'R2',
    }  # fmt: skip
    assert identify(bag, 'nomatch(x)', {}) == {'pump_id': 'P12_run3', 'rig_id': ''}
    meta = bag / 'metadata.yaml'
    text = meta.read_text().replace(
        'custom_data: null', 'custom_data:\n    pump_id: from-meta\n    rig_id: rig-m'
    )
    assert 'from-meta' in text, 'rosbags writes custom_data: null when there is none'
    meta.write_text(text)
    assert identify(bag, '', {'pump_id': 'S-44'}) == {'pump_id': 'from-meta', 'rig_id': 'rig-m'}


def test_drift_ranks_a_pump_whose_band_level_doubled_and_says_since_when():
    base = 1_700_000_000 * 10**9
    hour = 3600 * 10**9

    def rows(pump, levels):
        return [
            {'pump_id': pump, 'bag': f'{pump}-{k // 4}', 'start_time': base + k * hour // 2,
             'rms_overall': v, 'rms1': v, 'rms2': v, 'dba': None, 'alerts': 0,
             'cavitation_index': 0.01, 'backlash_impact_index': 0.01}
            for k, v in enumerate(levels)
        ]  # fmt: skip

    alerts = {'cavitation_index': 0.06, 'backlash_impact_index': 0.08}
    steady = pump_drift(rows('A', [1.0, 1.02, 0.98, 1.0, 1.01, 0.99, 1.0, 1.0]), alerts)
    doubled = pump_drift(rows('B', [1.0, 1.0, 1.0, 1.0, 1.0, 2.0, 2.0, 2.0]), alerts)
    assert steady['drift'] < 0.05
    assert doubled['drift'] == pytest.approx(1.0, abs=0.02)  # +6 dB = one doubling
    assert doubled['change'] == '+6.0 dB'
    assert doubled['since_ns'] == base + 5 * hour // 2
    assert steady['since_ns'] is None
    cavitating = pump_drift(
        [{**r, 'cavitation_index': 0.01 if k < 6 else 0.13}
         for k, r in enumerate(rows('C', [1.0] * 8))],
        alerts,
    )  # fmt: skip
    assert cavitating['feature'] == 'cavitation_index'
    assert cavitating['drift'] == pytest.approx(0.12 / 0.06)


def _corrupt_bag(path: Path) -> Path:
    path.mkdir(parents=True)
    (path / 'data_0.mcap').write_bytes(b'not an mcap file at all' * 10)
    return path


def _table(out: Path):
    return pq.read_table(out / 'fleet.parquet').to_pylist()


def test_a_fleet_rerun_replays_only_new_or_changed_bags_and_a_bad_bag_does_not_stop_it(
    tmp_path,
):
    fleet = tmp_path / 'fleet'
    cases = {
        'pumpA': Case('healthy', 1200, seconds=5.0, seed=1),
        'pumpB': Case('cavitation', 1500, seconds=5.0, onset_s=1.5, seed=2),
    }
    for name, case in cases.items():
        write_case(case, fleet / name)
    _corrupt_bag(fleet / 'pumpBad')
    out = tmp_path / 'out'
    common = ['--out', out, '--workers', 1, '--window-s', WINDOW_S, '--model-seconds', 0.5]
    first = _fleet(fleet, '--recursive', *common, cwd=tmp_path)
    assert first.returncode == 1, first.stderr  # a bag failed: said, the others done
    summary = json.loads((out / 'fleet.json').read_text())
    status = {Path(o['bag']).name: o['status'] for o in summary['outcomes']}
    assert status == {'pumpA': 'done', 'pumpB': 'done', 'pumpBad': 'failed'}
    (bad,) = [o for o in summary['outcomes'] if o['status'] == 'failed']
    assert 'pumpBad' in bad['bag'] and bad['error']
    rows = _table(out)
    assert len(rows) == 2 * _expected_windows(5.0)
    assert {(r['pump_id'], r['window']) for r in rows} == {
        (p, k) for p in cases for k in range(_expected_windows(5.0))
    }
    raised = {r['pump_id'] for r in rows if r['cavitation_level'] != 'OK'}
    assert raised == {'pumpB'}
    for o in summary['outcomes'][:2]:
        assert (Path(o['report']) / 'report.html').is_file()
    page = (out / 'fleet.html').read_text()
    assert 'pumpBad' in page and page.count('data:image/png;base64,') == 2
    assert 'bags/pumpA-' in page  # links to the bags' reports

    # Nothing new: nothing replayed (the failed bag is tried again).
    second = _fleet(fleet, '--recursive', *common, cwd=tmp_path)
    summary = json.loads((out / 'fleet.json').read_text())
    assert [o['status'] for o in summary['outcomes']] == ['current', 'current', 'failed']
    assert _table(out) == rows, second.stderr

    # A changed bag and a new one are replayed; the other stays.
    shutil.rmtree(fleet / 'pumpBad')
    shutil.rmtree(fleet / 'pumpA')
    write_case(Case('backlash', 2000, seconds=5.0, onset_s=1.0, seed=4), fleet / 'pumpA')
    write_case(Case('healthy', 900, seconds=3.0, seed=5), fleet / 'pumpC')
    third = _fleet(fleet, '--recursive', *common, cwd=tmp_path)
    assert third.returncode == 0, third.stderr
    summary = json.loads((out / 'fleet.json').read_text())
    status = {Path(o['bag']).name: o['status'] for o in summary['outcomes']}
    assert status == {'pumpA': 'done', 'pumpB': 'current', 'pumpC': 'done'}
    rows = _table(out)
    assert len(rows) == 2 * _expected_windows(5.0) + _expected_windows(3.0)
    assert {r['pump_id'] for r in rows if r['backlash_impact_level'] != 'OK'} == {'pumpA'}

    # Another configuration (window length) makes every report out of date.
    fourth = _fleet(fleet, '--recursive', *common, '--window-s', 1.0, cwd=tmp_path)
    assert fourth.returncode == 0, fourth.stderr
    summary = json.loads((out / 'fleet.json').read_text())
    assert [o['status'] for o in summary['outcomes']] == ['done'] * 3
    assert len(_table(out)) == 5 + 5 + 3


def _start(args, cwd, log):
    return subprocess.Popen(
        [str(BIN / 'dask'), *args], cwd=cwd, stdout=log, stderr=subprocess.STDOUT,
        start_new_session=True,
    )  # fmt: skip


def _kill(proc):
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGKILL)
    proc.wait(10)


def test_a_fleet_on_a_real_scheduler_survives_a_worker_killed_in_the_middle(tmp_path):
    fleet = tmp_path / 'fleet'
    labels = ['healthy', 'cavitation', 'backlash', 'healthy', 'cavitation', 'healthy']
    for k, label in enumerate(labels):
        write_case(Case(label, 1000 + 200 * k, seconds=6.0, onset_s=2.0, seed=k), fleet / f'p{k}')
    scheduler_file = tmp_path / 'scheduler.json'
    log = (tmp_path / 'cluster.log').open('w')
    procs = [_start(['scheduler', '--host', '127.0.0.1', '--port', '0', '--no-dashboard',
                     '--scheduler-file', str(scheduler_file)], tmp_path, log)]  # fmt: skip
    try:
        deadline = time.monotonic() + 60
        while not scheduler_file.exists() and time.monotonic() < deadline:
            time.sleep(0.2)
        assert scheduler_file.exists(), (tmp_path / 'cluster.log').read_text()
        # Without a nanny: a killed worker stays dead (a nanny would restart it).
        workers = [
            _start(['worker', '--scheduler-file', str(scheduler_file), '--nthreads', '1',
                    '--no-nanny', '--no-dashboard', '--name', f'w{k}'], tmp_path, log)
            for k in range(2)
        ]  # fmt: skip
        procs += workers
        watcher = Client(scheduler_file=str(scheduler_file), timeout='30s')
        watcher.wait_for_workers(2, timeout=60)
        out = tmp_path / 'out'
        client = subprocess.Popen(
            [str(BIN / 'gerotor'), 'fleet', str(fleet), '--recursive', '--out', str(out),
             '--scheduler-file', str(scheduler_file), '--window-s', str(WINDOW_S),
             '--model-seconds', '0.5'],
            cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        )  # fmt: skip
        lines = []
        killed, cut_off = None, []
        assert client.stderr is not None
        for line in client.stderr:
            lines.append(line)
            if line.startswith('fleet: 1/6 bags'):
                # Kill a worker while it runs a bag: that bag must be done by the other.
                names = {a: w['name'] for a, w in watcher.scheduler_info()['workers'].items()}
                busy = {a: keys for a, keys in watcher.processing().items() if keys}
                assert busy, 'no worker is running a bag after the first one ended'
                address, cut_off = next(iter(busy.items()))
                killed = workers[int(names[address][1:])]
                _kill(killed)
                break
        _, rest = client.communicate(timeout=300)
        stderr = ''.join(lines) + rest
        assert client.returncode == 0, stderr + (tmp_path / 'cluster.log').read_text()
        watcher.close()
    finally:
        for proc in reversed(procs):
            _kill(proc)
        log.close()
    assert killed is not None and cut_off
    summary = json.loads((out / 'fleet.json').read_text())
    assert [o['status'] for o in summary['outcomes']] == ['done'] * 6, summary['outcomes']
    # The bags cut off by the kill were finished by the other worker.
    cut_keys = {key.split('-')[2] for key in cut_off}  # gerotor-fleet-<bag_key>-<tag>
    redone = [o for o in summary['outcomes'] if o['bag_key'] in cut_keys]
    assert redone and all(not o['worker'].endswith(f':{killed.pid}') for o in redone)
    for o in summary['outcomes']:
        assert (Path(o['report']) / 'report.html').is_file()
    rows = _table(out)
    keys = [(r['bag'], r['window']) for r in rows]
    assert len(keys) == len(set(keys)) == 6 * _expected_windows(6.0)
    # No half-written report directory is left where the table is read from.
    assert not [p for p in (out / 'bags').iterdir() if not p.name.startswith('.')
                and not (p / 'fleet-entry.json').exists()]  # fmt: skip


def test_the_recorders_pump_and_rig_reach_the_fleet_through_the_bag_metadata(tmp_path):
    from gerotor_ros.bag.store import BagWriter

    writer = BagWriter(tmp_path / 'bag', custom_data={'pump_id': 'GP-0042', 'rig_id': 'R3'})
    writer.add_topic('/gerotor/daq/info', 'std_msgs/msg/String', latched=True)
    writer.close()
    assert identify(tmp_path / 'bag', '', {}) == {'pump_id': 'GP-0042', 'rig_id': 'R3'}


def test_the_docs_document_the_table_as_it_is_written():
    from gerotor_ros.fleet.table import markdown_schema

    doc = (Path(__file__).resolve().parents[1] / 'docs' / 'fleet.md').read_text()
    assert markdown_schema() in doc, 'docs/fleet.md: paste markdown_schema() as the column table'


def test_fleet_input_errors_are_one_line_with_exit_code_2(tmp_path):
    bag = write_case(Case('healthy', 1000, seconds=1.0), tmp_path / 'fleet' / 'a')
    missing = _fleet(bag, '--out', tmp_path / 'out', '--scheduler-file', tmp_path / 'no.json',
                     cwd=tmp_path)  # fmt: skip
    assert missing.returncode == 2
    assert missing.stderr.strip().splitlines()[-1].startswith('gerotor: error: no scheduler file')
    for args, text in (
        ([tmp_path / 'nothing'], 'no such bag'),
        ([tmp_path / 'fleet'], '--recursive'),
        ([bag, '--window-s', '0'], '--window-s'),
        ([bag, '--id-from', '(unclosed'], '--id-from'),
    ):
        done = _fleet(*args, '--out', tmp_path / 'out', cwd=tmp_path)
        assert done.returncode == 2, done.stderr
        assert 'Traceback' not in done.stderr and text in done.stderr, done.stderr


def test_a_fleet_of_bad_bags_only_still_writes_an_empty_table_and_the_reasons(tmp_path):
    _corrupt_bag(tmp_path / 'fleet' / 'x')
    _corrupt_bag(tmp_path / 'fleet' / 'y')
    done = _fleet(tmp_path / 'fleet', '--recursive', '--out', tmp_path / 'out', '--workers', 1,
                  cwd=tmp_path)  # fmt: skip
    assert done.returncode == 1, done.stderr
    assert 'Traceback' not in done.stderr
    assert _table(tmp_path / 'out') == []
    assert [n for n, _, _ in COLUMNS] == pq.read_schema(tmp_path / 'out' / 'fleet.parquet').names
    summary = json.loads((tmp_path / 'out' / 'fleet.json').read_text())
    assert summary['failed'] == 2 and all(o['error'] for o in summary['outcomes'])


def test_a_symlink_loop_among_the_bags_is_one_line_with_exit_code_2(tmp_path):
    loop = tmp_path / 'loop'
    loop.symlink_to(loop)  # points at itself
    done = _fleet(str(loop), '--out', str(tmp_path / 'fleet'), cwd=tmp_path)
    assert done.returncode == 2, done.stderr
    assert 'Symlink loop' in done.stderr and 'Traceback' not in done.stderr
