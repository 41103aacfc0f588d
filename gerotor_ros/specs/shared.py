"""Sub-specs that several nodes declare alike: the tach trigger and the gear train.

A node that needs the tach or the gear train lists these specs instead of writing its own
copy, so the name, unit, range and meaning of ``pulses_per_rev`` are the same everywhere.
"""

from __future__ import annotations

from gerotor_ros.core.params import ParamSpec

TACH_SPECS = [
    ParamSpec('tach_channel', 'tach', '', 'Name of the tach channel in daq/frames'),
    ParamSpec('pulses_per_rev', 1, '', 'Tach pulses per input revolution', 1, 100000),
    ParamSpec('tach_low_v', 1.5, 'V', 'Tach trigger re-arm level', -100.0, 100.0),
    ParamSpec('tach_high_v', 3.5, 'V', 'Tach trigger level', -100.0, 100.0),
]
"""The Schmitt trigger that turns a tach channel into pulse times."""

GEAR_TRAIN_SPECS = [
    ParamSpec(
        'teeth',
        [36, 31, 24],
        '',
        'Teeth of input, idle and output gear (daq/info gear_teeth wins)',
        6,
        400,
    ),
    ParamSpec(
        'rotor_lobes', 4, '', 'Lobes of the gerotor inner rotor (daq/info rotor_lobes wins)', 1, 20
    ),
]
"""The input -> idle -> output gear train and the pump on the output shaft."""
