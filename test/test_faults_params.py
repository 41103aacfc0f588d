"""Fault catalogue, parameters: what a typo, a mis-keyed or a broken file does.

The node (a real process) and ``gerotor params NODE --check`` judge a file the same way: a
clear one-line error and exit code 2, never a node silently started with its defaults.
"""

from __future__ import annotations

import subprocess

import pytest
from conftest import BIN

TIMEOUT_S = 60


def _node(node: str, *ros_args: str, env: dict[str, str]) -> subprocess.CompletedProcess[str]:
    """Start a node that must refuse its parameters (exit at once)."""
    return subprocess.run(
        [str(BIN / node), '--ros-args', *ros_args],
        capture_output=True, text=True, env=env, timeout=TIMEOUT_S,
    )  # fmt: skip


def _check(node: str, path) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [str(BIN / 'gerotor'), 'params', node, '--check', str(path)],
        capture_output=True, text=True, timeout=TIMEOUT_S,
    )  # fmt: skip


def _one_line_error(done: subprocess.CompletedProcess[str], *needles: str) -> None:
    assert done.returncode == 2, (done.stdout, done.stderr)
    assert 'Traceback' not in done.stderr, done.stderr
    for needle in needles:
        assert needle in done.stderr, done.stderr


# (node, file text, what the error says)
BAD_FILES = [
    pytest.param(
        'band_rms', 'band_rms:\n  ros__parameters:\n    band_split_hz: 2000.0\n',
        ["section 'band_rms' applies to no node", "'/**/band_rms'"], id='missing-namespace',
    ),
    pytest.param(
        'band_rms', '/**/band_rms:\n  ros__parameters:\n    band_splt_hz: 2000.0\n',
        ['band_splt_hz (did you mean band_split_hz?)'], id='typo-key',
    ),
    pytest.param(
        'detector', '/**/detector:\n  ros__parameters:\n    cavitation: {alrt: 0.5}\n',
        ['cavitation.alrt (did you mean cavitation.alert?)'], id='typo-nested-key',
    ),
    pytest.param(
        'detector', '/**/detector:\n  ros__parameters:\n    cavitation: {alert: 0.5, danger: 0.2}\n',
        ['thresholds need 0 < alert (0.5) < danger (0.2)'], id='alert-above-danger',
    ),
    pytest.param(
        'detector', '/**/detector:\n  ros__parameters:\n'
        '    backlash_impact: {min_speed_rpm: 3000.0, max_speed_rpm: 1000.0}\n',
        ['speed range is empty'], id='empty-speed-range',
    ),
    pytest.param(
        'band_rms', '/**/band_rms:\n  ros__parameters:\n    band_split_hz: [1\n',
        ['cannot read parameter file'], id='yaml-syntax',
    ),
    pytest.param(
        'band_rms', '/**/band_rms:\n  ros__parameters:\n    band_split_hz: true\n',
        ["parameter 'band_split_hz'"], id='bool-for-float',
    ),
    pytest.param(
        'band_rms', '/**/nosuchnode:\n  ros__parameters:\n    x: 1\n',
        ["no node is named 'nosuchnode'"], id='unknown-node',
    ),
    pytest.param(
        'band_rms', '- just\n- a list\n', ['expected a mapping of node names'], id='not-a-mapping',
    ),
]  # fmt: skip


@pytest.mark.parametrize(('node', 'text', 'needles'), BAD_FILES)
def test_a_bad_params_file_is_refused_by_the_node_and_by_check_alike(
    tmp_path, ros_env, node, text, needles
):
    path = tmp_path / 'params.yaml'
    path.write_text(text)
    _one_line_error(_check(node, path), *needles)
    _one_line_error(_node(node, '--params-file', str(path), env=ros_env), *needles)


def test_a_binary_or_missing_params_file_is_one_line_not_a_traceback(tmp_path, ros_env):
    binary = tmp_path / 'binary.yaml'
    binary.write_bytes(bytes(range(256)) * 4)
    _one_line_error(_check('tsa', binary), 'is not UTF-8 text')
    _one_line_error(_node('tsa', '--params-file', str(binary), env=ros_env), 'is not UTF-8 text')
    missing = tmp_path / 'missing.yaml'
    _one_line_error(_check('tsa', missing), 'cannot read parameter file', 'No such file')


def test_an_unknown_dash_p_name_is_refused_with_the_closest_name(ros_env):
    done = _node('band_rms', '-p', 'band_splt_hz:=3000.0', env=ros_env)
    _one_line_error(done, 'band_splt_hz (did you mean band_split_hz?)')
    # In the composed process a plain -p reaches all three nodes: a name one of them knows
    # is no typo for the others (tsa refuses the value itself).
    done = _node('monitors', '-p', 'samples_per_rev:=3', env=ros_env)
    _one_line_error(done, "error in TsaNode: parameter 'samples_per_rev'")
    done = _node('monitors', '-p', 'band_splt_hz:=3000.0', env=ros_env)
    _one_line_error(done, 'error in BandRmsNode', 'did you mean band_split_hz?')


@pytest.mark.parametrize('key', ['/**/band_rms', '/gerotor/band_rms', 'gerotor/band_rms', '/**'])
def test_every_key_rcl_applies_to_the_node_is_read_and_an_int_is_a_float(tmp_path, key):
    path = tmp_path / 'params.yaml'
    path.write_text(f'{key}:\n  ros__parameters:\n    band_split_hz: 2000\n')
    done = _check('band_rms', path)
    assert done.returncode == 0, done.stderr
    assert 'parameters of band_rms valid' in done.stdout
