"""Parameter specs: validation messages, YAML files in config/ in sync with the specs."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from gerotor_ros.core.errors import ParameterError
from gerotor_ros.core.params import ParamSet, ParamSpec, flatten_params, load_params_file
from gerotor_ros.executables import NODE_NAMES as NODE_MODULES
from gerotor_ros.specs import node_specs

CONFIG = Path(__file__).resolve().parents[1] / 'config'

SPECS = ParamSet(
    [
        ParamSpec('half_backlash_m', 0.25e-3, 'm', 'Half backlash', 0.0, 1e-3),
        ParamSpec('teeth', 36, '', 'Teeth', 6, 200),
        ParamSpec('mode', 'kinematic', '', 'Drive', choices=('kinematic', 'motor')),
        ParamSpec('bands_hz', [1.0, 2.0], 'Hz', 'Bands', 0.0, None),
        ParamSpec('latch', False, '', 'Latch alarms'),
    ]
)


def test_out_of_range_value_is_rejected_naming_parameter_value_and_range():
    with pytest.raises(ParameterError) as err:
        SPECS.validate({'half_backlash_m': -1e-4})
    assert str(err.value) == (
        "parameter 'half_backlash_m': value -0.0001 m is outside the allowed range [0, 0.001] m"
    )


@pytest.mark.parametrize(
    ('values', 'message'),
    [
        ({'teeth': 3}, "'teeth': value 3 is outside the allowed range [6, 200]"),
        ({'teeth': 36.0}, "'teeth': expected int, got 36.0"),
        ({'mode': 'turbo'}, "value 'turbo' is not one of 'kinematic', 'motor'"),
        ({'bands_hz': [1.0, -2.0]}, 'value -2.0 Hz is outside the allowed range [0, inf] Hz'),
        ({'latch': 1}, "'latch': expected true/false, got 1"),
        ({'half_backlash_m': float('nan')}, 'is not finite'),
        ({'speed': 1.0}, 'unknown parameter(s) speed'),
    ],
)
def test_wrong_values_are_rejected_clearly(values, message):
    with pytest.raises(ParameterError, match='.*') as err:
        SPECS.validate(values)
    assert message in str(err.value)


def test_integer_is_accepted_for_a_float_parameter_and_converted():
    assert SPECS.validate({'half_backlash_m': 0})['half_backlash_m'] == 0.0
    assert isinstance(SPECS.validate({'half_backlash_m': 0})['half_backlash_m'], float)


def test_a_default_outside_its_own_range_is_a_programming_error():
    with pytest.raises(ParameterError, match='outside the allowed range'):
        ParamSet([ParamSpec('x', 5.0, '', 'x', 0.0, 1.0)])


def test_params_file_sections_match_by_node_name_and_wildcard(tmp_path):
    path = tmp_path / 'p.yaml'
    path.write_text(
        '/**:\n  ros__parameters:\n    teeth: 30\n'
        '/gerotor/model:\n  ros__parameters:\n    mode: motor\n'
        'other:\n  ros__parameters:\n    teeth: 99\n'
    )
    assert load_params_file(path, 'model') == {'teeth': 30, 'mode': 'motor'}


@pytest.mark.parametrize('node', sorted(NODE_MODULES))
def test_config_yaml_lists_exactly_the_spec_parameters_with_valid_values(node):
    path = CONFIG / f'{node}.yaml'
    specs = node_specs(node)
    document = yaml.safe_load(path.read_text())
    # '/**/node' matches the node in any namespace (a bare 'node' key would only match a
    # node in the root namespace, and ours live in /gerotor).
    assert list(document) == [f'/**/{node}'], f'{path} must hold one section /**/{node}'
    values = flatten_params(document[f'/**/{node}']['ros__parameters'])
    assert list(values) == specs.names(), f'{path} and the spec of {node} differ'
    specs.validate(values, complete=True)
    # The shipped file documents the defaults; scenario files elsewhere override them.
    assert specs.validate(values) == specs.defaults()


def test_every_yaml_in_config_names_known_nodes_and_validates():
    # config/diagnostics holds the diagnostic_aggregator's analyzers, not a gerotor node's.
    for path in sorted(p for p in CONFIG.rglob('*.yaml') if p.parent.name != 'diagnostics'):
        document = yaml.safe_load(path.read_text())
        for section in document:
            assert str(section).startswith('/**/'), (
                f'{path}: use /**/{section} to match any namespace'
            )
            node = str(section).rstrip('/').split('/')[-1]
            assert node in NODE_MODULES, f'{path}: unknown node {section!r}'
            node_specs(node).validate(load_params_file(path, node))


NODES_DOC = CONFIG.parent / 'docs' / 'nodes.md'
"""Where the node reference with the parameter tables lives."""


def _doc_table(section: str) -> list[str]:
    """Return the rows of the first parameter table under ``### section`` of docs/nodes.md."""
    lines = NODES_DOC.read_text().splitlines()
    start = next(i for i, line in enumerate(lines) if line.split(' (')[0] == f'### {section}')
    first = next(i for i in range(start, len(lines)) if lines[i].startswith('| parameter |'))
    end = next((i for i in range(first, len(lines)) if not lines[i].startswith('|')), len(lines))
    return lines[first:end]


@pytest.mark.parametrize('node', sorted(NODE_MODULES))
def test_the_documented_parameter_tables_are_the_specs(node):
    # Exact text: `gerotor params NODE` prints the table (sim_rig's model.* rows are
    # documented with the model in docs/model.md).
    rows = [
        r for r in node_specs(node).markdown_table().splitlines() if not r.startswith('| `model.')
    ]
    assert _doc_table(node) == rows, (
        f'docs/nodes.md ### {node}: paste the output of `gerotor params {node}`'
    )


def test_the_diagnostic_aggregator_analyzers_cover_every_status_the_nodes_publish():
    document = yaml.safe_load((CONFIG / 'diagnostics' / 'aggregator.yaml').read_text())
    analyzers = document['analyzers']['ros__parameters']
    names = [f'gerotor/{n}' for n in NODE_MODULES if n != 'monitors'] + [
        'gerotor/cavitation',
        'gerotor/backlash_impact',
        'gerotor/sensor/accel_x',
    ]

    def matches(analyzer: dict, name: str) -> bool:
        return (name in analyzer.get('expected', [])
                or any(name.startswith(s) for s in analyzer.get('startswith', []))
                or any(c in name for c in analyzer.get('contains', [])))  # fmt: skip

    groups = [a for a in analyzers.values() if isinstance(a, dict)]
    assert all(a['type'] == 'diagnostic_aggregator/GenericAnalyzer' for a in groups)
    for name in names:
        assert sum(matches(a, name) for a in groups) == 1, name
