"""The one list of the package's node executables, from which every other list is derived.

``setup.py`` (console scripts), the ``gerotor`` CLI (``gerotor params``), ``gerotor up``,
the launch files, the parameter-spec registry and the benches read their node names from
:data:`EXECUTABLES`; ``test/test_executables.py`` proves that they agree. This module imports
only the standard library: ``setup.py`` loads it by path, before any dependency exists, and
every node executable imports the package before rclpy.
"""

from __future__ import annotations

from dataclasses import dataclass

ROLES = ('source', 'monitor', 'composed', 'bag', 'viewer')
"""What an executable is in the graph. Sources publish samples and are activated last
(nothing must miss their first block); monitors turn samples into features and alerts;
``composed`` hosts several monitors in one process; ``bag`` nodes record or play bags;
viewers serve the live data to a UI."""


@dataclass(frozen=True)
class Executable:
    """One node executable (a console script ``NAME`` running ``gerotor_ros.nodes.NAME:main``).

    Attributes
    ----------
    name : str
        Executable and node name.
    role : str
        One of :data:`ROLES`.
    summary : str
        One line: what it does.
    hosts : tuple of str
        For a ``composed`` executable, the nodes it runs in one process.
    """

    name: str
    role: str
    summary: str
    hosts: tuple[str, ...] = ()

    @property
    def module(self) -> str:
        """Return the module whose ``main`` the console script runs."""
        return f'gerotor_ros.nodes.{self.name}'

    @property
    def entry_point(self) -> str:
        """Return the console-script entry of ``setup.py``."""
        return f'{self.name} = {self.module}:main'


EXECUTABLES = (
    Executable('sim_rig', 'source', 'simulated rig: the dynamic model behind a DAQ'),
    Executable('daq', 'source', 'real DAQ back ends (NI-DAQmx, sound card) and recordings'),
    Executable('encoder', 'source', 'input-shaft angle from a tach, a serial counter or NI'),
    Executable('tsa', 'monitor', 'angle-domain resampling, TSA and frame features per channel'),
    Executable('band_rms', 'monitor', 'band RMS, mesh harmonics and A-weighted level'),
    Executable('detector', 'monitor', 'cavitation and backlash-impact alarms, sensor faults'),
    Executable(
        'monitors', 'composed', 'tsa, band_rms and detector in one process',
        hosts=('tsa', 'band_rms', 'detector'),
    ),
    Executable('recorder', 'bag', 'records the graph into a rosbag2 bag (MCAP)'),
    Executable('player', 'bag', 'plays a bag back on its topics'),
    Executable('foxglove', 'viewer', 'Foxglove WebSocket server of the live data'),
)  # fmt: skip
"""Every node executable, sources first, then monitors in the order the replay runs them."""

NAMES = tuple(e.name for e in EXECUTABLES)
"""Every executable's name."""

NODE_NAMES = tuple(e.name for e in EXECUTABLES if e.role != 'composed')
"""Executables that are one node each (with a parameter spec of their own)."""

MONITOR_NODES = tuple(e.name for e in EXECUTABLES if e.role == 'monitor')
"""The monitors: the nodes whose processing the offline replay repeats."""

SOURCE_NODES = tuple(e.name for e in EXECUTABLES if e.role == 'source')
"""The nodes that publish samples."""


def executable(name: str) -> Executable:
    """Return the executable called ``name``.

    Raises
    ------
    KeyError
        If there is no such executable (the message lists the known ones).
    """
    for e in EXECUTABLES:
        if e.name == name:
            return e
    raise KeyError(f'unknown executable {name!r}; known: {", ".join(NAMES)}')
