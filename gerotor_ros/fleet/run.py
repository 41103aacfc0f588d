"""``gerotor fleet``: replay many bags on Dask distributed, skip what is current, one table.

Each bag is one task: :func:`analyse_bag` replays it on a worker (the replay of
``gerotor replay``, with windows), writes its report directory and ``windows.json`` (its
rows of the table) into a fresh directory and renames it into place, so a worker killed
half-way leaves no report that looks finished; the scheduler gives the task to another
worker. The client then reads every bag's rows and writes the table and ``fleet.html``.

A report is current when its ``fleet-entry.json`` holds the same key: the bag's content
fingerprint and the effective configuration (monitor parameters, baseline file content,
model seconds, window length, identity pattern, program and schema versions).
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import shutil
import time
import traceback
import uuid
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from gerotor_ros.core.errors import GerotorError
from gerotor_ros.fleet.bags import fingerprint, identify
from gerotor_ros.fleet.settings import FLEET_SCHEMA_VERSION, FleetSettings

CONNECT_TIMEOUT_S = 30
"""How long the client tries to reach an existing scheduler (s)."""

ENTRY = 'fleet-entry.json'
ROWS = 'windows.json'


def report_dir(out: Path, bag: Path) -> Path:
    """Return the report directory of ``bag``: its name and a hash of its path (unique)."""
    tag = hashlib.sha256(str(bag.resolve()).encode()).hexdigest()[:8]
    safe = ''.join(c if c.isalnum() or c in '-_.' else '_' for c in bag.name)
    return out / 'bags' / f'{safe}-{tag}'


def read_entry(directory: Path) -> dict[str, Any] | None:
    """Return a report directory's ``fleet-entry.json`` (None if absent or unreadable)."""
    try:
        entry = json.loads((directory / ENTRY).read_text())
    except (OSError, ValueError):
        return None
    return entry if isinstance(entry, dict) else None


def analyse_bag(bag: str, settings: FleetSettings, key: str, bag_key: str) -> dict[str, Any]:
    """Replay one bag and write its report directory; the task a worker runs.

    Returns
    -------
    dict
        The outcome: ``bag``, ``status`` (``done`` or ``failed``), ``error``, ``report``
        (the report directory), ``windows``, ``seconds`` (wall time), ``worker`` (host:pid).
    """
    from gerotor_ros.bag.report import replay_and_report
    from gerotor_ros.fleet.table import window_rows

    started = time.monotonic()
    path = Path(bag)
    final = report_dir(Path(settings.out), path)
    scratch = final.with_name(f'.{final.name}.{uuid.uuid4().hex[:8]}')
    outcome: dict[str, Any] = {
        'bag': bag,
        'bag_key': bag_key,
        'key': key,
        'report': str(final),
        'worker': f'{os.uname().nodename}:{os.getpid()}',
    }
    try:
        document, measured, _ = replay_and_report(
            path,
            scratch,
            settings.params,
            settings.model_seconds,
            jobs=1,
            window_s=settings.window_s,
        )
        identity = {'bag': bag, 'bag_key': bag_key}
        identity.update(identify(path, settings.id_from, measured.info.extra))
        rows = window_rows(measured, settings.params, identity)
        (scratch / ROWS).write_text(json.dumps(rows, allow_nan=True) + '\n')
        entry = {
            **identity,
            'key': key,
            'status': 'done',
            'windows': len(rows),
            'duration_s': measured.duration_s,
            'start_ns': measured.t0_ns,
            'alerts': document['alerts'],
            'problems': document['problems'],
        }
        (scratch / ENTRY).write_text(json.dumps(entry, indent=2) + '\n')
        _swap_into_place(scratch, final)
        outcome.update(status='done', error='', windows=len(rows), pump_id=identity['pump_id'])
    except Exception as exc:  # one bag's failure is its outcome; the fleet goes on
        shutil.rmtree(scratch, ignore_errors=True)
        expected = isinstance(exc, GerotorError)  # a bad bag or input, said in one line
        outcome.update(
            status='failed', error=str(exc) if expected else f'{type(exc).__name__}: {exc}',
            windows=0,
        )  # fmt: skip
        if not expected:  # a bug: the traceback goes to fleet.json's outcome
            outcome['traceback'] = traceback.format_exc()
    outcome['seconds'] = time.monotonic() - started
    return outcome


def _swap_into_place(scratch: Path, final: Path) -> None:
    """Replace ``final`` by ``scratch`` (the old report removed only once the new is whole)."""
    old = final.with_name(f'.{final.name}.old-{uuid.uuid4().hex[:8]}')
    if final.exists():
        final.rename(old)
    scratch.rename(final)
    shutil.rmtree(old, ignore_errors=True)


@dataclass
class FleetRun:
    """What a fleet run did: every bag's outcome and the files written."""

    outcomes: list[dict[str, Any]] = field(default_factory=list)
    table: Path | None = None
    csv: Path | None = None
    page: Path | None = None
    summary: Path | None = None
    rows: int = 0
    workers: int = 0

    def count(self, status: str) -> int:
        """Return how many bags ended with ``status`` (done, current or failed)."""
        return sum(1 for o in self.outcomes if o['status'] == status)


Progress = Callable[[str], None]


def _eta_text(seconds: float) -> str:
    seconds = max(0, round(seconds))
    if seconds < 60:
        return f'{seconds} s'
    minutes, s = divmod(seconds, 60)
    if minutes < 60:
        return f'{minutes} min {s:02d} s'
    hours, m = divmod(minutes, 60)
    return f'{hours} h {m:02d} min'


def _client(scheduler: str, scheduler_file: str, workers: int) -> tuple[Any, Any]:
    """Return (client, cluster or None): an existing scheduler, or a LocalCluster."""
    from distributed import Client, LocalCluster

    if scheduler or scheduler_file:
        where = scheduler or f'the scheduler of {scheduler_file}'
        if scheduler_file and not Path(scheduler_file).is_file():
            raise GerotorError(f'no scheduler file {scheduler_file}')
        try:
            if scheduler:
                return Client(scheduler, timeout=CONNECT_TIMEOUT_S), None
            return Client(scheduler_file=scheduler_file, timeout=CONNECT_TIMEOUT_S), None
        except (OSError, TimeoutError, ValueError) as exc:
            raise GerotorError(f'cannot reach {where}: {exc}') from None
    n = workers or (os.cpu_count() or 1)
    # One single-threaded process per core: the replay is numba and numpy under the GIL.
    cluster = LocalCluster(
        n_workers=n,
        threads_per_worker=1,
        processes=True,
        # No dashboard; its HTTP server (health routes) on any free local port, not 8787.
        scheduler_kwargs={'dashboard': False, 'dashboard_address': '127.0.0.1:0'},
        silence_logs=logging.ERROR,
    )
    return Client(cluster), cluster


def run_fleet(
    bags: Sequence[Path],
    settings: FleetSettings,
    scheduler: str = '',
    scheduler_file: str = '',
    workers: int = 0,
    force: bool = False,
    progress: Progress | None = None,
) -> FleetRun:
    """Replay every bag not current, then write the table, ``fleet.json`` and ``fleet.html``.

    Parameters
    ----------
    bags : sequence of Path
        The bags (:func:`~gerotor_ros.fleet.bags.find_bags`).
    settings : FleetSettings
        The analysis of every bag.
    scheduler, scheduler_file : str
        Address (``tcp://host:8786``) or scheduler file of an existing Dask cluster; without
        either a LocalCluster of ``workers`` processes (default: one per core) runs here.
    workers : int
        Processes of the LocalCluster (0 = one per core).
    force : bool
        Replay every bag, current or not.
    progress : callable, optional
        Called with one line of text per bag finished.
    """
    from distributed import as_completed

    from gerotor_ros.fleet.page import write_page
    from gerotor_ros.fleet.table import write_table

    out = Path(settings.out)
    (out / 'bags').mkdir(parents=True, exist_ok=True)
    say = progress or (lambda text: None)
    config = settings.config_digest()
    run = FleetRun()
    todo: list[tuple[Path, str, str]] = []
    for bag in bags:
        try:
            bag_key = fingerprint(bag)
        except OSError as exc:
            run.outcomes.append(
                {'bag': str(bag), 'status': 'failed', 'error': f'cannot read: {exc}', 'windows': 0}
            )
            continue
        key = f'{bag_key}-{config}'
        entry = read_entry(report_dir(out, bag))
        if not force and entry is not None and entry.get('key') == key:
            run.outcomes.append(
                {'bag': str(bag), 'status': 'current', 'error': '', 'key': key,
                 'report': str(report_dir(out, bag)), 'windows': entry.get('windows', 0),
                 'pump_id': entry.get('pump_id', '')}
            )  # fmt: skip
        else:
            todo.append((bag, key, bag_key))
    total = len(bags)
    current = run.count('current')
    if current:
        say(f'fleet: {current} of {total} bags current, {len(todo)} to replay')
    if todo:
        client, cluster = _client(scheduler, scheduler_file, workers)
        try:
            run.workers = len(client.scheduler_info().get('workers', {}))
            started = time.monotonic()
            futures = {
                client.submit(
                    analyse_bag, str(bag), settings, key, bag_key, pure=False,
                    key=f'gerotor-fleet-{bag_key}-{uuid.uuid4().hex[:6]}',
                ): bag
                for bag, key, bag_key in todo
            }  # fmt: skip
            finished = 0
            for future in as_completed(futures):
                bag = futures[future]
                try:
                    outcome = future.result()
                except Exception as exc:  # the worker died on it too often (KilledWorker)
                    outcome = {
                        'bag': str(bag), 'status': 'failed', 'windows': 0,
                        'error': f'{type(exc).__name__}: {exc}',
                    }  # fmt: skip
                run.outcomes.append(outcome)
                finished += 1
                elapsed = time.monotonic() - started
                eta = elapsed / finished * (len(todo) - finished)
                done = current + finished
                state = outcome['status']
                detail = f': {outcome["error"]}' if state == 'failed' else ''
                say(
                    f'fleet: {done}/{total} bags, {outcome["bag"]} {state}'
                    f'{detail} ({outcome.get("seconds", 0.0):.1f} s), ETA {_eta_text(eta)}'
                )
        finally:
            client.close()
            if cluster is not None:
                cluster.close()
    order = {str(b): i for i, b in enumerate(bags)}
    run.outcomes.sort(key=lambda o: order.get(o['bag'], len(order)))
    rows: list[dict[str, Any]] = []
    for outcome in run.outcomes:
        if outcome['status'] in ('done', 'current'):
            rows.extend(json.loads((Path(outcome['report']) / ROWS).read_text()))
    run.rows = len(rows)
    run.table, run.csv = write_table(rows, out)
    run.summary = out / 'fleet.json'
    document = {
        'schema_version': FLEET_SCHEMA_VERSION,
        'config_key': config,
        'window_s': settings.window_s,
        'bags': len(bags),
        'done': run.count('done'),
        'current': run.count('current'),
        'failed': run.count('failed'),
        'rows': run.rows,
        'outcomes': run.outcomes,
    }
    run.page, ranking = write_page(rows, run.outcomes, settings, out)
    document['ranking'] = ranking
    run.summary.write_text(json.dumps(document, indent=2, allow_nan=False, default=str) + '\n')
    return run
