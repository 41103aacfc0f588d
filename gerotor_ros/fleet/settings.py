"""What every bag of a fleet run is analysed with, and the key it gives each report."""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import gerotor_ros
from gerotor_ros.core.monitoring.config import MonitoringParams

FLEET_SCHEMA_VERSION = 1
"""Version of the table's schema and of ``fleet-entry.json`` (part of every key)."""


@dataclass(frozen=True)
class FleetSettings:
    """What every bag of a run is analysed with (sent to the workers).

    Attributes
    ----------
    out : str
        The fleet's output directory (workers write ``bags/<name>`` into it: it must be on
        a file system they share with the client).
    params : MonitoringParams
        The monitors' parameters.
    model_seconds : float
        Simulated seconds per bag (s; 0 = no model comparison).
    window_s : float
        Length of the table's windows (s).
    id_from : str
        Regular expression naming the pump (and rig) from a bag's path ('' = metadata).
    """

    out: str
    params: MonitoringParams
    model_seconds: float = 4.0
    window_s: float = 10.0
    id_from: str = ''

    def key_material(self) -> dict[str, Any]:
        """Return everything of the configuration that changes a bag's results."""
        baseline = self.params.detector.get('baseline_file') or ''
        baseline_digest = (
            hashlib.sha256(Path(baseline).read_bytes()).hexdigest() if baseline else ''
        )
        return {
            'params': asdict(self.params),
            'baseline': baseline_digest,
            'model_seconds': self.model_seconds,
            'window_s': self.window_s,
            'id_from': self.id_from,
            'version': gerotor_ros.__version__,
            'schema': FLEET_SCHEMA_VERSION,
        }

    def config_digest(self) -> str:
        """Return the configuration's part of every key (16 hex digits)."""
        text = json.dumps(self.key_material(), sort_keys=True, default=str)
        return hashlib.sha256(text.encode()).hexdigest()[:16]
