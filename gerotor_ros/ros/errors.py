"""Exceptions of the ROS layer (the core's are in :mod:`gerotor_ros.core.errors`)."""


class NodeFinishedError(Exception):
    """Raised from a callback when a node has done its job (e.g. a finite simulation).

    Not an error of the node: :func:`gerotor_ros.ros.node.run_nodes` ends the process with
    exit code 0 when a node raises it.
    """
