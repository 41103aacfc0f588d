"""The study checklist (``gerotor model checklist``): what it prints, writes and scores.

The checklist itself asserts the physics (each item compares a measured number with the
study's); this test runs it like a user does and keeps the findings table of docs/study.md
in line with its output, and the items that pass today from silently failing later.
"""

from __future__ import annotations

import json
import math
import re
import subprocess
from dataclasses import dataclass

from conftest import BIN, CONFIG

from gerotor_ros.study.checklist import ORDER, findings_table

PASSING = tuple(i for i in ORDER if i not in ('B2', 'E3'))
"""Items that pass with the defaults; the others are explained in docs/study.md."""

STUDY_DOC = CONFIG.parent / 'docs' / 'study.md'
"""Where the findings table is documented."""

REL_TOL = 0.02
"""Relative tolerance on each number of the measured column.

The checklist's numbers are statistics of seeded simulations, many of them of vibro-impact
runs with contact loss, which are chaotic: another CPU (other SIMD widths and FMA use in the
compiled RK4 kernel, FFT and BLAS code paths) rounds differently, the trajectories part
after a few hundred mesh cycles, and what stays is the statistics (RMS, spectra, contact
ratios, fits), which agree within about 1-2 % between integrators and step sizes. Measured
between two machines: R^2 0.926 / 0.927 (0.1 %), 73.64 / 73.67 rpm (0.04 %). 2 % covers
that with margin and still fails a number that is off by 10 %. Where it is larger, one unit
of the last printed digit is allowed instead (two rounded values of nearly equal numbers can
differ by one): the floor for numbers printed near zero (``0.000``, ``0.003``) and for
rounded percentages.
"""

_NUMBER = re.compile(r'(?<![\w.])-?\d+(?:\.\d+)?(?:e[+-]?\d+)?')
"""A number of the measured text; not the digits of a name (``HR2``, ``a12``), and ``-`` is a
sign only where no word precedes it (``-32 dB``, but ``3-8 kHz`` is 3 and 8)."""

_HEADER = '| # | check | result | measured | expected |'
_SCORE = re.compile(r'^Score: \*\*(\d+) / (\d+)\*\*\.$')


@dataclass(frozen=True)
class Row:
    """One row of a findings table: the measured column split into text and numbers."""

    id: str
    title: str
    passed: bool
    skeleton: str
    numbers: tuple[str, ...]
    expected: str


def parse_findings(text: str) -> tuple[list[Row], tuple[int, int]]:
    """Return the rows and the score (passed, items) of the findings table in ``text``."""
    lines = text.splitlines()
    start = lines.index(_HEADER) + 2  # the header and the |---| line
    rows = []
    for line in lines[start:]:
        if not line.startswith('|'):
            break
        cells = line[2:-2].split(' | ')
        assert len(cells) == 5, f'not a findings row: {line!r}'
        item, title, result, measured, expected = cells
        assert result in ('PASS', '**FAIL**'), f'{item}: result {result!r}'
        rows.append(
            Row(
                item,
                title,
                result == 'PASS',
                _NUMBER.sub('#', measured),
                tuple(_NUMBER.findall(measured)),
                expected,
            )
        )
    score = next(m for m in map(_SCORE.match, lines[start:]) if m)
    return rows, (int(score[1]), int(score[2]))


def _last_digit(number: str) -> float:
    """Return one unit of the last printed digit of ``number`` (``'2.09e+08'``: 1e6)."""
    mantissa, _, exponent = number.partition('e')
    decimals = len(mantissa.partition('.')[2])
    return 10.0 ** (int(exponent or 0) - decimals)


def numbers_agree(documented: str, measured: str) -> bool:
    """Return whether two printed numbers agree within :data:`REL_TOL` or one last digit."""
    slack = max(_last_digit(documented), _last_digit(measured))
    # The 1e-9 keeps a difference of exactly one digit (0.004 - 0.003) inside in binary.
    return math.isclose(
        float(documented), float(measured), rel_tol=REL_TOL, abs_tol=slack * (1 + 1e-9)
    )


def compare_findings(documented: str, measured: str) -> list[str]:
    """Return what differs between a documented findings table and a fresh one (empty: same).

    Items, titles, expected values and PASS/FAIL must be the same, and the measured column
    the same text; only its numbers may differ, within :func:`numbers_agree`.
    """
    doc_rows, doc_score = parse_findings(documented)
    run_rows, run_score = parse_findings(measured)
    if [r.id for r in doc_rows] != [r.id for r in run_rows]:
        return [f'items {[r.id for r in doc_rows]} != {[r.id for r in run_rows]}']
    problems = []
    for d, r in zip(doc_rows, run_rows, strict=True):
        if (d.title, d.expected) != (r.title, r.expected):
            problems.append(f'{d.id}: title or expected value changed')
        if d.passed != r.passed:
            problems.append(f'{d.id}: documented {"PASS" if d.passed else "FAIL"}, now '
                            f'{"PASS" if r.passed else "FAIL"}')  # fmt: skip
        if d.skeleton != r.skeleton or len(d.numbers) != len(r.numbers):
            problems.append(f'{d.id}: measured text changed: {d.skeleton!r} -> {r.skeleton!r}')
            continue
        for x, y in zip(d.numbers, r.numbers, strict=True):
            if not numbers_agree(x, y):
                problems.append(f'{d.id}: {x} documented, {y} measured')
    if doc_score != run_score:
        problems.append(f'score {doc_score} documented, {run_score} measured')
    return problems


def _document(**changes: tuple[bool, str]) -> dict:
    """Return a small checklist.json-like document; ``changes`` replace (passed, measured)."""
    checks = {
        'D4': (True, 'Spearman 0.963, R^2 0.927'),
        'E4': (True, 'knee at 2500 rpm; speed ripple at f_p 3.79 -> 73.67 rpm (2000 -> 3000)'),
        'T1': (True, 'mesh line in 3/3 TSAs; 70 Hz in idler TSA -32 dB re input (64 averages)'),
        'T3': (True, 'once-per-rev envelope modulation output 0.000, idle 0.003, input 0.033'),
        'B2': (False, 'peak at 0.2 mm, plateau spread 7.4 % for b >= 0.16'),
    }
    checks.update(changes)
    rows = [
        {'id': k, 'title': f'item {k}', 'passed': p, 'measured': m, 'expected': 'target +-2 %'}
        for k, (p, m) in checks.items()
    ]
    return {'checks': rows, 'score': sum(p for p, _ in checks.values()), 'items': len(rows)}


def test_the_findings_comparison_takes_cpu_scatter_and_rejects_real_changes():
    documented = findings_table(_document())
    assert compare_findings(documented, documented) == []
    # What another CPU gave: third-digit differences.
    other_cpu = _document(
        D4=(True, 'Spearman 0.963, R^2 0.926'),
        E4=(True, 'knee at 2500 rpm; speed ripple at f_p 3.79 -> 73.64 rpm (2000 -> 3000)'),
        T3=(True, 'once-per-rev envelope modulation output 0.000, idle 0.004, input 0.033'),
    )
    assert compare_findings(documented, findings_table(other_cpu)) == []
    # A number off by 10 %.
    off = _document(
        E4=(True, 'knee at 2500 rpm; speed ripple at f_p 3.79 -> 81.04 rpm (2000 -> 3000)')
    )
    assert compare_findings(documented, findings_table(off)) == [
        'E4: 73.67 documented, 81.04 measured'
    ]
    off = _document(D4=(True, 'Spearman 0.963, R^2 1.020'))
    assert compare_findings(documented, findings_table(off)) == [
        'D4: 0.927 documented, 1.020 measured'
    ]
    # A sign or a small number that moved beyond its last digit.
    off = _document(
        T1=(True, 'mesh line in 3/3 TSAs; 70 Hz in idler TSA 32 dB re input (64 averages)')
    )
    assert compare_findings(documented, findings_table(off)) == ['T1: -32 documented, 32 measured']
    off = _document(
        T3=(True, 'once-per-rev envelope modulation output 0.000, idle 0.006, input 0.033')
    )
    assert compare_findings(documented, findings_table(off)) == [
        'T3: 0.003 documented, 0.006 measured'
    ]
    # A verdict that flipped (the score moves with it).
    flipped = _document(B2=(True, 'peak at 0.2 mm, plateau spread 7.4 % for b >= 0.16'))
    assert compare_findings(documented, findings_table(flipped)) == [
        'B2: documented FAIL, now PASS',
        'score (4, 5) documented, (5, 5) measured',
    ]
    # Other words, or a number more or fewer, are another finding.
    reworded = _document(D4=(True, 'Spearman 0.963, R^2 0.927, slope 1.2'))
    assert compare_findings(documented, findings_table(reworded))[0].startswith(
        'D4: measured text changed'
    )


def test_the_documented_findings_table_lists_every_item():
    rows, (score, items) = parse_findings(STUDY_DOC.read_text())
    assert [r.id for r in rows] == list(ORDER)
    assert (score, items) == (sum(r.passed for r in rows), len(ORDER))
    assert {r.id for r in rows if r.passed} >= set(PASSING)


def test_checklist_prints_one_line_per_item_and_the_documented_table_is_its_output(tmp_path):
    out = tmp_path / 'checklist'
    done = subprocess.run(
        [str(BIN / 'gerotor'), 'model', 'checklist', '--out', str(out)],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert done.returncode == 0, done.stderr
    lines = done.stdout.splitlines()
    items = [line for line in lines if line[:3].strip() in ORDER]
    assert [line.split()[0] for line in items] == list(ORDER)
    assert all(line.split()[1] in ('PASS', 'FAIL') for line in items)
    document = json.loads((out / 'checklist.json').read_text())
    assert document['items'] == 21
    assert document['score'] == sum(c['passed'] for c in document['checks'])
    assert f'score {document["score"]}/21' in lines
    passed = {c['id'] for c in document['checks'] if c['passed']}
    assert set(PASSING) <= passed, f'items that passed before now fail: {set(PASSING) - passed}'
    assert (out / 'checklist.png').stat().st_size > 20_000
    problems = compare_findings(STUDY_DOC.read_text(), findings_table(document))
    assert not problems, 'docs/study.md findings: paste the table of a fresh run\n' + '\n'.join(
        problems
    )
