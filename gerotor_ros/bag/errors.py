"""Errors of the bag tools."""

from gerotor_ros.core.errors import GerotorError


class BagError(GerotorError):
    """A bag is missing, unreadable or lacks what a command needs."""
