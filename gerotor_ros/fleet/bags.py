"""Finding the bags of a fleet, fingerprinting their content and naming their pump."""

from __future__ import annotations

import glob
import hashlib
import re
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import yaml

from gerotor_ros.bag.errors import BagError
from gerotor_ros.bag.store import STORAGE_SUFFIXES, WRITING, bag_directories

FINGERPRINT_BYTES = 1 << 20
"""Bytes read from the start and from the end of each storage file for its fingerprint."""

_PART = re.compile(r'^(?P<base>.+)_(?P<k>[0-9]+)$')


def is_bag(path: Path) -> bool:
    """Return True if ``path`` is a bag directory (metadata.yaml or a storage file in it)."""
    if not path.is_dir():
        return False
    if (path / 'metadata.yaml').is_file():
        return True
    return any(p.suffix in STORAGE_SUFFIXES for p in path.iterdir() if p.is_file())


def _is_split_part(path: Path) -> bool:
    """Return True for ``name_K`` beside a bag ``name``: a later part of a split recording."""
    match = _PART.match(path.name)
    return match is not None and is_bag(path.with_name(match.group('base')))


def find_bags(patterns: Sequence[str], recursive: bool = False) -> list[Path]:
    """Return the bags named by ``patterns`` (directories or glob patterns), sorted, unique.

    A directory that is not a bag is searched for bags below it with ``recursive`` (and is
    an error without). The later parts of a split bag (``name_1`` ...) are part of ``name``,
    not bags of their own.

    Raises
    ------
    BagError
        If a pattern matches nothing, or names a directory without bags.
    """
    found: set[Path] = set()
    for pattern in patterns:
        matches = sorted(glob.glob(pattern, recursive=recursive)) or (
            [pattern] if Path(pattern).exists() else []
        )
        if not matches:
            raise BagError(f'{pattern}: no such bag or directory')
        for match in matches:
            try:
                path = Path(match).resolve(strict=Path(match).is_symlink())
            except (RuntimeError, OSError) as exc:  # a symlink loop, a dangling link
                raise BagError(f'{match}: {exc}') from None
            if is_bag(path):
                found.add(path)
            elif path.is_dir() and recursive:
                found.update(p.parent.resolve() for p in path.rglob('metadata.yaml'))
                found.update(
                    p.parent.resolve()
                    for suffix in STORAGE_SUFFIXES
                    for p in path.rglob(f'*{suffix}')
                )
            elif path.is_dir():
                raise BagError(f'{match} is not a bag directory (give --recursive to search it)')
            elif len(matches) == 1:
                raise BagError(f'{match} is not a bag directory')
    # A recorder's unfinished part (BAG/.writing/...) is part of BAG, not a bag.
    bags = sorted(p for p in found if not _is_split_part(p) and WRITING not in p.parts)
    if not bags:
        raise BagError(f'no bag in {" ".join(patterns)}')
    return bags


def fingerprint(bag: Path) -> str:
    """Return a fingerprint of the bag's content (16 hex digits).

    Over every file of every part: its name, its size, its first and last MiB. A recording
    that changed (appended to, rewritten, another bag copied over it) changes it; a copy to
    another directory or a touched file does not. Reading 2 MiB per file keeps a rerun over
    hundreds of one-hour bags quick, where hashing everything would read them all again.
    """
    digest = hashlib.sha256()
    for number, part in enumerate(bag_directories(bag)):
        for path in sorted(p for p in part.iterdir() if p.is_file()):
            size = path.stat().st_size
            digest.update(f'{number}/{path.name}\0{size}\0'.encode())
            with path.open('rb') as f:
                digest.update(f.read(FINGERPRINT_BYTES))
                if size > FINGERPRINT_BYTES:
                    f.seek(max(FINGERPRINT_BYTES, size - FINGERPRINT_BYTES))
                    digest.update(f.read())
    return digest.hexdigest()[:16]


def bag_custom_data(bag: Path) -> dict[str, str]:
    """Return the ``custom_data`` of the bag's metadata.yaml (empty if none or unreadable)."""
    try:
        document = yaml.safe_load((bag / 'metadata.yaml').read_text())
        data = document['rosbag2_bagfile_information'].get('custom_data') or {}
    except (OSError, yaml.YAMLError, KeyError, TypeError, AttributeError, UnicodeDecodeError):
        return {}
    return {str(k): str(v) for k, v in data.items()} if isinstance(data, dict) else {}


def identify(bag: Path, id_from: str, stream_extra: dict[str, Any]) -> dict[str, str]:
    """Return ``pump_id`` and ``rig_id`` of a bag.

    In order: the ``id_from`` regular expression searched in the bag's path (named groups
    ``pump`` and ``rig``, or the first group as the pump), the bag's metadata
    ``custom_data`` (``pump_id``, ``rig_id``, as the recorder writes them), the stream's
    ``daq/info`` (``pump_id``, ``rig_id``), and last the bag directory's name as the pump.
    """
    pump = rig = ''
    if id_from:
        match = re.search(id_from, bag.as_posix())
        if match:
            named = match.groupdict()
            pump = named.get('pump') or (match.group(1) if match.re.groups else match.group(0))
            rig = named.get('rig') or ''
    custom = bag_custom_data(bag)
    pump = pump or custom.get('pump_id', '') or str(stream_extra.get('pump_id', '') or '')
    rig = rig or custom.get('rig_id', '') or str(stream_extra.get('rig_id', '') or '')
    return {'pump_id': pump or bag.name, 'rig_id': rig}
