"""The on-disk cache of the diagnosis's model grids (a ``GridStore`` of core's diagnosis).

Kept out of core, which reads no environment and writes no files of its own: the replay
and the benches hand :func:`grid_store` to the diagnosis.
"""

from __future__ import annotations

import os
import pickle
from pathlib import Path
from typing import Any

CACHE_ENV = 'GEROTOR_CACHE_DIR'
"""Directory of the model-grid cache (default ``~/.cache/gerotor_ros``; empty = no cache)."""


class DiskGridStore:
    """Model grids pickled into one file per key under ``root``.

    Parameters
    ----------
    root : Path
        Directory of the files (created on the first write).
    """

    def __init__(self, root: Path) -> None:
        self.root = root

    def _file(self, key: str) -> Path:
        return self.root / f'diagnosis_grid_{key}.pkl'

    def load(self, key: str) -> list[dict[str, Any]] | None:
        """Return the grid stored under ``key`` by an earlier run, if any and readable."""
        path = self._file(key)
        if not path.is_file():
            return None
        try:
            with path.open('rb') as f:
                points = pickle.load(f)
        except (OSError, pickle.UnpicklingError, EOFError, AttributeError, TypeError):
            return None  # a damaged or foreign file: run the grid again
        return points if isinstance(points, list) else None

    def save(self, key: str, points: list[dict[str, Any]]) -> None:
        """Store a grid for later runs; a cache that cannot be written is only a slower rerun."""
        path = self._file(key)
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            part = path.with_suffix(f'.{os.getpid()}.tmp')
            with part.open('wb') as f:
                pickle.dump(points, f)
            part.replace(path)  # atomic: a reader never sees half a file
        except OSError:
            pass


def grid_store() -> DiskGridStore | None:
    """Return the store ``GEROTOR_CACHE_DIR`` names (default ``~/.cache/gerotor_ros``).

    Returns None when the variable is set but empty: no grid is kept across runs.
    """
    root = os.environ.get(CACHE_ENV, str(Path.home() / '.cache' / 'gerotor_ros'))
    return DiskGridStore(Path(root)) if root else None
