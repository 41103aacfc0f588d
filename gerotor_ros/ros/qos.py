"""QoS profiles of the gerotor topics, and matching best-effort publishers."""

import copy
from typing import Any

from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    QoSProfile,
    ReliabilityPolicy,
)

LATCHED = QoSProfile(
    depth=1,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
    history=HistoryPolicy.KEEP_LAST,
)
"""``daq/info``: the CameraInfo pattern, a late subscriber still gets the description."""

STREAM = QoSProfile(
    depth=200,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
    history=HistoryPolicy.KEEP_LAST,
)
"""Features and encoder readings: reliable with ~1 s of headroom at 200 messages/s."""

FRAMES = QoSProfile(
    depth=1000,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
    history=HistoryPolicy.KEEP_LAST,
)
"""``daq/frames``: reliable with ~20 s of 1024-sample blocks at 51.2 kHz of headroom on both
sides, so a consumer that stalls for seconds (a first numba compile, a loaded machine)
catches up instead of losing blocks: keep-last history gives no backpressure."""

EVENTS = QoSProfile(
    depth=100,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
    history=HistoryPolicy.KEEP_LAST,
)
"""``alerts`` and ``/diagnostics``."""


ADAPT_PERIOD_S = 1.0
"""How often subscribers look at the QoS their publishers offer (s)."""


def offers_best_effort(node: Any, topic: str) -> bool:
    """Return True if a publisher of ``topic`` offers best effort only.

    A reliable subscription does not match such a publisher (SensorDataQoS, the ROS
    convention for sensor drivers): nothing would arrive, silently.
    """
    return any(
        info.qos_profile.reliability == ReliabilityPolicy.BEST_EFFORT
        for info in node.get_publishers_info_by_topic(topic)
    )


def best_effort(profile: QoSProfile) -> QoSProfile:
    """Return a copy of ``profile`` with best-effort reliability (history and depth kept)."""
    adapted = copy.copy(profile)
    adapted.reliability = ReliabilityPolicy.BEST_EFFORT
    return adapted
