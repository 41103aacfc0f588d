"""``gerotor model run`` / ``sweep`` as a user runs them: files, JSON schema, numbers."""

from __future__ import annotations

import csv
import json
import subprocess

import pytest
from conftest import BIN


def _gerotor(*args: str, cwd) -> subprocess.CompletedProcess:
    return subprocess.run([str(BIN / 'gerotor'), *args], capture_output=True, text=True, cwd=cwd)


def test_model_run_writes_the_documented_json_csv_and_figure(tmp_path):
    out = tmp_path / 'run'
    # Rigid coupling: the spec's prototype chain.
    done = _gerotor(
        'model', 'run', '--speed-rpm', '700', '--out', str(out),
        '--set', 'coupling_stiffness_nm_rad=1e12', cwd=tmp_path,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    run = json.loads((out / 'run.json').read_text())
    assert run['mesh_frequency_hz'] == 420.0
    assert len(run['dte_harmonics_m']) == 10
    assert run['impact_regime'] == 'none' and run['contact_loss_ratio'] == 0.0
    assert run['acc_rms_m_s2'] == pytest.approx(147.0, rel=0.05)  # spec prototype; here 152
    assert run['parameters']['half_backlash_12_m'] == 0.25e-3
    assert run['protocol']['mesh_periods'] == 500 and run['protocol']['discard_periods'] == 300
    assert (out / 'run.png').stat().st_size > 10_000
    with (out / 'run.csv').open() as handle:
        rows = list(csv.DictReader(handle))
    assert float(rows[0]['acc_rms_m_s2']) == pytest.approx(run['acc_rms_m_s2'])


def test_backlash_sweep_shows_backlash_matters_only_at_large_fluctuation(tmp_path):
    out = tmp_path / 'sweep'
    done = _gerotor(
        'model', 'sweep', '--kind', 'backlash', '--quick', '--out', str(out), cwd=tmp_path
    )
    assert done.returncode == 0, done.stderr
    assert 'backlash sweep: 6/6 points' in done.stderr
    sweep = json.loads((out / 'sweep.json').read_text())
    assert sweep['kind'] == 'backlash'
    keys = {'input_speed_rpm', 'fluctuation_factor', 'half_backlash_mm', 'acc_rms_m_s2', 'rms0',
            'rms1', 'rms2', 'contact_loss_ratio', 'impact_regime'}  # fmt: skip
    assert all(keys <= set(p) for p in sweep['points'])
    variation = sweep['findings']['acc_rms_variation_by_lambda']
    assert variation['0']['relative_span'] < 0.05  # lambda 0: backlash irrelevant
    assert variation['3']['max_over_min'] > 1.5  # lambda 3: backlash changes the response
    assert (out / 'sweep.png').exists() and (out / 'sweep.csv').exists()


def test_bad_model_parameter_is_one_clear_line_and_exit_code_2(tmp_path):
    done = _gerotor(
        'model', 'run', '--out', str(tmp_path), '--set', 'damping_ratio_mesh12=1.5', cwd=tmp_path
    )
    assert done.returncode == 2
    assert (
        "parameter 'damping_ratio_mesh12': value 1.5 is outside the allowed range" in done.stderr
    )
    assert 'Traceback' not in done.stderr
