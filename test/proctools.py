"""The processes a test (or a bench) started, found by their ROS_DOMAIN_ID in /proc."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any


def domain_processes(domain: str) -> list[tuple[int, list[bytes]]]:
    """Return (pid, argv) of every live process started with ``ROS_DOMAIN_ID=domain``."""
    found = []
    for proc in Path('/proc').iterdir():
        if not proc.name.isdigit() or int(proc.name) == os.getpid():
            continue
        try:
            env = (proc / 'environ').read_bytes().split(b'\0')
            argv = (proc / 'cmdline').read_bytes().split(b'\0')
        except OSError:
            continue
        if f'ROS_DOMAIN_ID={domain}'.encode() in env:
            found.append((int(proc.name), argv))
    return found


def node_pid(node: str, domain: str) -> int | None:
    """Return the pid of console script ``node`` (run as ``python .venv/bin/<node>``)."""
    script = f'/bin/{node}'.encode()
    for pid, argv in domain_processes(domain):
        if any(a.endswith(script) for a in argv[:2]):
            return pid
    return None


def tree_rss_mib(root: int) -> dict[int, float]:
    """Return the resident memory (MiB) of process ``root`` and of each of its descendants."""
    parents: dict[int, int] = {}
    rss: dict[int, int] = {}
    for stat in Path('/proc').glob('[0-9]*/stat'):
        try:
            fields = stat.read_text().rsplit(')', 1)[1].split()
        except OSError:
            continue
        pid = int(stat.parent.name)
        parents[pid], rss[pid] = int(fields[1]), int(fields[21])
    tree, grew = {root}, True
    while grew:
        grew = False
        for pid, ppid in parents.items():
            if ppid in tree and pid not in tree:
                tree.add(pid)
                grew = True
    page = os.sysconf('SC_PAGE_SIZE') / 2**20
    return {pid: rss[pid] * page for pid in tree if pid in rss}


def start_up(
    args: list[str], env: dict[str, str], until: str, timeout: float
) -> tuple[Any, list[str]]:
    """Start ``gerotor up ARGS`` and read its status lines until one holds ``until``.

    Returns the process (its stdout still open) and the lines read; the caller stops it.
    """
    import subprocess
    import sys
    import time

    gerotor = Path(sys.executable).parent / 'gerotor'
    proc = subprocess.Popen([str(gerotor), 'up', *args], stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, env=env)  # fmt: skip
    lines = []
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        line = proc.stdout.readline() if proc.stdout else ''
        lines.append(line)
        if all(text in line for text in until) or not line:
            break
    return proc, lines
