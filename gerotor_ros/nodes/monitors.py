"""``monitors``: the tsa, band_rms and detector nodes in one process (composed).

The same three nodes, topics, parameters and services as their separate executables; they
share one process and one executor. Every monitor subscribes to the raw ``daq/frames``
stream, and rclpy's cost per received message (an executor wake-up and wait-set rebuild)
is paid once per process: composed, the three monitors use about a third less CPU at
51.2 kHz x 1024-sample blocks (``bench/README.md``). Use it where CPU is tight; separate
processes isolate a failing node from the others.
"""

from __future__ import annotations

from gerotor_ros.nodes.band_rms import BandRmsNode
from gerotor_ros.nodes.detector import DetectorNode
from gerotor_ros.nodes.tsa import TsaNode
from gerotor_ros.ros.node import run_nodes


def main(args: list[str] | None = None) -> int:
    """Run band_rms, tsa and detector in one process (console script)."""
    return run_nodes([BandRmsNode, TsaNode, DetectorNode], args)


if __name__ == '__main__':
    raise SystemExit(main())
