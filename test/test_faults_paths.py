"""Fault catalogue, paths: odd output names are taken literally, never run by a shell."""

from __future__ import annotations

import signal
import subprocess

import pytest
from bagtools import synthetic_stream, write_bag
from conftest import BIN

ODD_NAMES = [
    pytest.param('$(touch pwned)', id='command-substitution'),
    pytest.param('a;touch pwned', id='semicolon'),
    pytest.param('sub/../bag with spaces', id='dot-dot-and-spaces'),
    pytest.param('ünïcödé-bag', id='unicode'),
]


@pytest.mark.parametrize('name', ODD_NAMES)
def test_a_recorder_output_name_is_a_literal_directory(launch, ros_client, tmp_path, name):
    (tmp_path / 'sub').mkdir()
    recorder = launch('recorder', '-p', f'output:={tmp_path / name}')
    assert ros_client.spin_until(
        lambda: 'recording into' in recorder.stderr + recorder.stdout, timeout=20.0
    ), recorder.stderr
    assert recorder.stop(signal.SIGINT) == 0, recorder.stderr
    assert (tmp_path / name / 'metadata.yaml').exists(), sorted(p.name for p in tmp_path.iterdir())
    assert not list(tmp_path.rglob('pwned'))


@pytest.mark.parametrize('name', ODD_NAMES)
def test_a_replay_output_name_is_a_literal_directory(tmp_path, name):
    names, samples = synthetic_stream(1.0, 1200.0)
    write_bag(tmp_path / 'bag', names, samples)
    (tmp_path / 'sub').mkdir()
    done = subprocess.run(
        [str(BIN / 'gerotor'), 'replay', str(tmp_path / 'bag'), '--out', str(tmp_path / name),
         '--model-seconds', '0'],
        capture_output=True, text=True, cwd=tmp_path, timeout=120,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert (tmp_path / name / 'report.json').exists()
    assert not list(tmp_path.rglob('pwned'))
