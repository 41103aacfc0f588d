"""Render a replay report the way a reader sees it: a headless Chromium screenshot.

Run: ``.venv/bin/python bench/report_screenshot.py REPORT_DIR [--out page.png]`` (needs
``chromium``, e.g. ``apt-get install chromium``). The figures are PNGs inside the page, so
this checks what matplotlib drew and how the page lays it out: units on every axis and
table, a spectrum per channel, the alarm colour legend. Look at the PNG it writes.
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
from pathlib import Path


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('report', help='a gerotor replay --out directory')
    parser.add_argument('--out', default='report_page.png', help='screenshot to write')
    parser.add_argument('--height', type=int, default=3000, help='page height (px)')
    args = parser.parse_args()
    page = Path(args.report).resolve() / 'report.html'
    browser = shutil.which('chromium') or shutil.which('chromium-browser')
    if browser is None or not page.exists():
        print(f'needs chromium and {page}', file=sys.stderr)
        return 2
    done = subprocess.run(
        [browser, '--headless', '--no-sandbox', '--disable-gpu', '--hide-scrollbars',
         f'--window-size=1200,{args.height}', f'--screenshot={Path(args.out).resolve()}',
         page.as_uri()],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    print(f'{args.out}: {"written" if done.returncode == 0 else done.stderr.strip()}')
    return done.returncode


if __name__ == '__main__':
    raise SystemExit(main())
