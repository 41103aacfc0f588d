"""Fault catalogue, bags and outputs: damaged metadata, outputs that cannot be written."""

from __future__ import annotations

import json
import subprocess

import pytest
from bagtools import synthetic_stream, write_bag
from conftest import BIN
from rosbags.rosbag2 import StoragePlugin

from gerotor_ros.bag.replay import replay_bag
from gerotor_ros.bag.store import read_messages


def _gerotor(*args, cwd) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [str(BIN / 'gerotor'), *args], capture_output=True, text=True, cwd=cwd, timeout=300
    )


@pytest.mark.parametrize(
    'storage', [StoragePlugin.MCAP, StoragePlugin.SQLITE3], ids=['mcap', 'sqlite3']
)
@pytest.mark.parametrize(
    'damage',
    [b'\xff\xfe\x00 not utf-8 \x80', b'rosbag2_bagfile_information: [unclosed\n'],
    ids=['not-utf8', 'not-yaml'],
)
def test_a_damaged_metadata_file_is_named_and_the_storage_file_beside_it_is_read(
    tmp_path, storage, damage
):
    names, samples = synthetic_stream(2.0, 1200.0)
    bag = tmp_path / 'bag'
    write_bag(bag, names, samples, storage=storage)
    intact = sum(1 for _ in read_messages(bag))
    (bag / 'metadata.yaml').write_bytes(damage)
    result, contents = replay_bag(bag)
    assert sum(contents.counts.values()) == intact
    assert any('does not open' in p for p in contents.problems), contents.problems
    assert result.blocks == samples.shape[0] // 1024
    info = _gerotor('bag', 'info', str(bag), cwd=tmp_path)
    assert info.returncode == 0 and 'Traceback' not in info.stderr, info.stderr
    assert 'does not open' in info.stdout + info.stderr
    done = _gerotor('replay', str(bag), '--out', str(tmp_path / 'rep'), '--model-seconds', '0',
                    cwd=tmp_path)  # fmt: skip
    assert done.returncode == 0, done.stderr
    report = json.loads((tmp_path / 'rep' / 'report.json').read_text())
    assert any('does not open' in p for p in report['problems'])


def test_a_replay_output_that_cannot_be_written_fails_before_the_replay(tmp_path):
    names, samples = synthetic_stream(1.0, 1200.0)
    write_bag(tmp_path / 'bag', names, samples)
    (tmp_path / 'file').write_text('x')
    for out in (tmp_path / 'file', tmp_path / 'file' / 'under'):
        done = _gerotor('replay', str(tmp_path / 'bag'), '--out', str(out), cwd=tmp_path)
        assert done.returncode == 2, done.stderr
        assert 'Traceback' not in done.stderr and 'replay:' not in done.stderr, done.stderr
        assert f'--out {out}' in done.stderr


def test_a_split_part_whose_close_was_cut_short_is_listed_when_the_bag_closes(
    tmp_path, monkeypatch
):
    import yaml

    from gerotor_ros.bag import store

    writer = store.BagWriter(tmp_path / 'bag', split_duration_s=1.0)
    writer.add_topic('/gerotor/daq/info', 'std_msgs/msg/String')
    data = bytes.fromhex('00010000') + (4).to_bytes(4, 'little') + b'abc\x00'
    for k in range(25):  # 3 parts: 0-0.9 s, 1.0-1.9 s, 2.0-2.4 s
        writer.write('/gerotor/daq/info', 10**18 + k * 10**8, data)
    real, calls = store._merge_metadata, []

    def cut_short(base, part_metadata):  # the last part's first merge does not happen
        calls.append(part_metadata)
        if len(calls) == 2:
            raise OSError(5, 'Input/output error')
        real(base, part_metadata)

    monkeypatch.setattr(store, '_merge_metadata', cut_short)
    writer.close()
    listed = yaml.safe_load((tmp_path / 'bag' / 'metadata.yaml').read_text())
    files = listed['rosbag2_bagfile_information']['relative_file_paths']
    assert files == ['bag.mcap', 'bag_1.mcap', 'bag_2.mcap']
    assert not (tmp_path / 'bag' / '.writing').exists()
    assert sum(1 for _ in store.read_messages(tmp_path / 'bag')) == 25
