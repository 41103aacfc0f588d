"""Critical fluctuation factors against the quasi-static answer and the model's own runs."""

from __future__ import annotations

import json
import subprocess

import pytest
from conftest import BIN

from gerotor_ros.core.errors import ParameterError
from gerotor_ros.core.model.analysis import Protocol, analyse_operating_point
from gerotor_ros.core.model.critical import critical_fluctuation_factors
from gerotor_ros.core.model.params import ModelParams

# No gear error and constant mesh stiffness: only the drag torque loads the meshes.
SMOOTH = dict(ste_scale=0.0, stiffness_harmonics=0)


def test_quasi_static_contact_loss_is_where_the_drag_torque_reverses():
    """At 100 rpm the chamber frequency (10 Hz) is far below every mode: the mesh force
    T_d (1 + lambda/2 sin) / r_b reaches zero at lambda = 2 (peak-to-peak over mean)."""
    params = ModelParams.from_mapping(**SMOOTH)
    found = critical_fluctuation_factors(params, 100.0, Protocol(mesh_periods=300,
                                         discard_periods=150), resolution=0.02)  # fmt: skip
    assert found.contact_loss == pytest.approx(2.0, abs=0.06)
    # Past the reversal the teeth must cross the whole backlash (0.5 mm) while the torque is
    # negative: back-side contact needs a larger lambda, but not a much larger one.
    assert found.back_side is not None and 2.05 < found.back_side < 3.0


def test_the_bracket_holds_the_crossing_at_700_rpm():
    params = ModelParams.from_mapping()
    proto = Protocol()
    found = critical_fluctuation_factors(params, 700.0, proto, resolution=0.1)
    assert found.contact_loss is not None and 0 < found.contact_loss < 4
    assert found.back_side is not None and found.back_side >= found.contact_loss

    def losing(lam: float) -> bool:
        s = analyse_operating_point(params.replace(fluctuation_factor=lam), 700.0, proto).summary
        return s['contact_loss_ratio'] > 0 or s['contact_loss_ratio_23'] > 0

    assert losing(found.contact_loss)
    assert not losing(found.contact_loss - found.resolution - 1e-9)


@pytest.mark.parametrize(
    ('kwargs', 'match'),
    [
        ({'speed_rpm': 0.0}, 'positive'),
        ({'speed_rpm': 700.0, 'grid': (0.5, 1.0)}, 'start at 0'),
        ({'speed_rpm': 700.0, 'resolution': 0.0}, 'resolution'),
    ],
)
def test_bad_arguments_are_refused(kwargs, match):
    with pytest.raises(ParameterError, match=match):
        critical_fluctuation_factors(ModelParams.from_mapping(), **kwargs)


def test_cli_prints_the_critical_factors_per_speed(tmp_path):
    out = tmp_path / 'critical.json'
    done = subprocess.run(
        [str(BIN / 'gerotor'), 'model', 'critical', '--speed-rpm', '100', '--out', str(out),
         '--mesh-periods', '300', '--discard-periods', '150',
         '--set', 'ste_scale=0', '--set', 'stiffness_harmonics=0'],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    rows = json.loads(out.read_text())['critical_fluctuation_factor']
    assert rows[0]['speed_rpm'] == 100.0
    assert rows[0]['contact_loss'] == pytest.approx(2.0, abs=0.1)
    assert 'contact loss from lambda' in done.stderr
