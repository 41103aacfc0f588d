"""The study checklist (``gerotor model checklist``): what it prints, writes and scores.

The checklist itself asserts the physics (each item compares a measured number with the
study's); this test runs it like a user does and keeps the README's findings table equal to
its output, and the items that pass today from silently failing later.
"""

from __future__ import annotations

import json
import subprocess

from conftest import BIN, CONFIG

from gerotor_ros.checklist import ORDER, findings_table

PASSING = tuple(i for i in ORDER if i not in ('B2', 'E3'))
"""Items that pass with the defaults; the others are explained in the README."""


def test_checklist_prints_one_line_per_item_and_the_readme_table_is_its_output(tmp_path):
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
    readme = (CONFIG.parent / 'README.md').read_text()
    assert findings_table(document) in readme, 'README findings: regenerate from checklist.json'
