"""The package's layout: floors, no circles, modules of a readable size, one list of executables.

Read statically from the source (every ``import`` and ``from ... import``, also those inside
functions and ``TYPE_CHECKING`` blocks: a lazy import is still a dependency).
"""

from __future__ import annotations

import ast
import re
import subprocess
import sys
from pathlib import Path

import pytest

from gerotor_ros.executables import (
    EXECUTABLES,
    MONITOR_NODES,
    NAMES,
    NODE_NAMES,
    executable,
)

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / 'gerotor_ros'

FLOORS = {
    'core': 0,
    'executables': 1,
    'topics': 1,
    'paths': 1,
    'cache': 1,
    'warmup': 1,
    'sources': 1,
    'specs': 2,
    'bag': 3,
    'study': 3,
    'fleet': 4,
    'ros': 4,
    'nodes': 5,
    'cli': 6,
}
"""Each room of the package and its floor: a room imports only rooms on lower floors."""

MAX_LINES = 500
"""Modules longer than this say why in their docstring (a paragraph with 'long')."""


def _module_name(path: Path) -> str:
    parts = path.relative_to(ROOT).with_suffix('').parts
    return '.'.join(parts[:-1] if parts[-1] == '__init__' else parts)


def _modules() -> dict[str, Path]:
    return {_module_name(p): p for p in sorted(PACKAGE.rglob('*.py'))}


def _imports(path: Path, name: str) -> set[str]:
    """Return the gerotor_ros modules that ``path`` (module ``name``) imports."""
    tree = ast.parse(path.read_text())
    package = name if path.name == '__init__.py' else name.rpartition('.')[0]
    found: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split('.')[: len(package.split('.')) - node.level + 1]
                module = '.'.join([*base, node.module] if node.module else base)
            else:
                module = node.module or ''
            # ``from gerotor_ros.core import errors`` imports the module gerotor_ros.core.errors
            # (the package's __init__ runs too, but it is no dependency on its code)
            submodules = {f'{module}.{a.name}' for a in node.names} & set(_modules())
            found.update(submodules or {module})
    modules = _modules()
    return {m for m in found if m in modules and m != name}


def _graph() -> dict[str, set[str]]:
    return {name: _imports(path, name) for name, path in _modules().items()}


def _room(module: str) -> str | None:
    parts = module.split('.')
    return parts[1] if len(parts) > 1 else None


def test_every_room_has_a_floor():
    rooms = {_room(m) for m in _modules()} - {None}
    assert rooms <= set(FLOORS), f'rooms without a floor: {sorted(rooms - set(FLOORS))}'


def test_core_imports_nothing_outside_core():
    outside = {
        (m, d)
        for m, deps in _graph().items()
        if _room(m) == 'core'
        for d in deps
        if _room(d) != 'core' and d != 'gerotor_ros'
    }
    assert not outside, f'core imports from outside core: {sorted(outside)}'


def test_no_room_imports_one_on_its_floor_or_above():
    wrong = set()
    for module, deps in _graph().items():
        room = _room(module)
        if room is None:
            continue
        for dep in deps:
            other = _room(dep)
            if other is not None and other != room and FLOORS[other] >= FLOORS[room]:
                wrong.add(f'{module} ({room}, floor {FLOORS[room]}) -> {dep} '
                          f'({other}, floor {FLOORS[other]})')  # fmt: skip
    assert not wrong, '\n'.join(sorted(wrong))


def test_no_import_cycles():
    graph = _graph()
    # The package's face (gerotor_ros/__init__.py) sets thread variables only; edges to it
    # are not dependencies on other code.
    graph = {m: {d for d in deps if d != 'gerotor_ros'} for m, deps in graph.items()}
    state: dict[str, int] = {}
    cycles: list[list[str]] = []

    def visit(node: str, path: list[str]) -> None:
        state[node] = 1
        for dep in sorted(graph.get(node, ())):
            if state.get(dep) == 1:
                cycles.append([*path[path.index(dep) :], dep] if dep in path else [node, dep])
            elif dep not in state:
                visit(dep, [*path, dep])
        state[node] = 2

    for node in sorted(graph):
        if node not in state:
            visit(node, [node])
    assert not cycles, 'import cycles: ' + '; '.join(' -> '.join(c) for c in cycles)


def test_a_long_module_says_why():
    unexplained = []
    for name, path in _modules().items():
        lines = len(path.read_text().splitlines())
        if lines <= MAX_LINES:
            continue
        doc = ast.get_docstring(ast.parse(path.read_text())) or ''
        if not re.search(r'\blong', doc):
            unexplained.append(f'{name}: {lines} lines')
    assert not unexplained, f'over {MAX_LINES} lines without a reason: {unexplained}'


def test_the_layout_checks_can_fail(tmp_path, monkeypatch):
    """The graph reader sees a relative import, a lazy import and a from-import of a module."""
    pkg = tmp_path / 'gerotor_ros' / 'core'
    pkg.mkdir(parents=True)
    (tmp_path / 'gerotor_ros' / '__init__.py').write_text('')
    (tmp_path / 'gerotor_ros' / 'cli.py').write_text('')
    (pkg / '__init__.py').write_text('')
    (pkg / 'a.py').write_text('from . import b\n\ndef f():\n    from gerotor_ros import cli\n')
    (pkg / 'b.py').write_text('from gerotor_ros.core.a import f\n')
    monkeypatch.setattr(sys.modules[__name__], 'ROOT', tmp_path)
    monkeypatch.setattr(sys.modules[__name__], 'PACKAGE', tmp_path / 'gerotor_ros')
    graph = _graph()
    assert graph['gerotor_ros.core.a'] == {'gerotor_ros.core.b', 'gerotor_ros.cli'}
    assert graph['gerotor_ros.core.b'] == {'gerotor_ros.core.a'}
    with pytest.raises(AssertionError, match='import cycles'):
        test_no_import_cycles()
    with pytest.raises(AssertionError, match='core imports from outside core'):
        test_core_imports_nothing_outside_core()


# ------------------------------------------------------------------ one list of executables


def test_every_executable_has_a_node_module_and_nothing_else_does():
    modules = {p.stem for p in (PACKAGE / 'nodes').glob('*.py')} - {'__init__'}
    assert modules == set(NAMES)
    for e in EXECUTABLES:
        assert 'def main(' in (PACKAGE / 'nodes' / f'{e.name}.py').read_text(), e.name
    assert executable('monitors').hosts == MONITOR_NODES
    with pytest.raises(KeyError, match='known: sim_rig'):
        executable('band_rsm')


def test_setup_installs_one_console_script_per_executable():
    script = (
        'import runpy, sys, setuptools\n'
        'seen = {}\n'
        'setuptools.setup = lambda **kw: seen.update(kw)\n'
        "sys.argv = ['setup.py']\n"
        "runpy.run_path('setup.py', run_name='__main__')\n"
        "print('\\n'.join(seen['entry_points']['console_scripts']))\n"
    )
    out = subprocess.run(
        [sys.executable, '-c', script], cwd=ROOT, capture_output=True, text=True, check=True
    ).stdout.split()
    entries = [line for line in ' '.join(out).split(' ') if line]
    names = {entries[i] for i in range(0, len(entries), 3)}
    assert names == {*NAMES, 'gerotor'}
    # The installed environment has them too (the bootstrap's editable install).
    for name in NAMES:
        assert (Path(sys.executable).parent / name).exists(), name


def test_specs_cli_up_launch_and_benches_derive_their_lists():
    from gerotor_ros.cli import build_parser
    from gerotor_ros.ros.bringup import MONITORS
    from gerotor_ros.specs import NODE_SPECS

    assert tuple(NODE_SPECS) == NODE_NAMES
    assert MONITORS == MONITOR_NODES
    params = next(
        a for a in build_parser()._subparsers._group_actions[0].choices['params']._actions
        if a.dest == 'node'
    )  # fmt: skip
    assert tuple(params.choices) == NODE_NAMES
    for launch in (ROOT / 'launch').glob('*.launch.py'):
        text = launch.read_text()
        assert 'MONITOR_NODES' in text and "'band_rms', 'tsa'" not in text, launch.name
    assert 'MONITOR_NODES' in (ROOT / 'bench' / 'bench_soak.py').read_text()
    for name in NODE_NAMES:
        assert (ROOT / 'config' / f'{name}.yaml').is_file(), name
