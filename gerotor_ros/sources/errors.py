"""The one error of the sources: a recording or a device that cannot be opened or read."""

from __future__ import annotations

from gerotor_ros.core.errors import GerotorError


class SourceError(GerotorError):
    """A source cannot be opened or read; the message says what to do."""
