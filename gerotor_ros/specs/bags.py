"""Parameter specs of the bag nodes: recorder and player."""

from __future__ import annotations

from gerotor_ros.core.params import ParamSet, ParamSpec

RECORDER_SPECS = ParamSet(
    [
        ParamSpec('output', 'bags/gerotor', '', 'Bag directory to create (must not exist)'),
        ParamSpec('storage', 'mcap', '', 'Storage format', choices=('mcap', 'sqlite3')),
        ParamSpec('append', False, '', 'If the output bag exists, add parts after its last one (a restart after a crash)'),
        ParamSpec('topics', ['/gerotor/daq/*', '/gerotor/encoder/*', '/gerotor/sim/*', '/gerotor/monitor/*', '/gerotor/band_rms/*', '/gerotor/tsa/*', '/gerotor/alerts', '/diagnostics'], '', 'Topics to record (fnmatch patterns)'),
        ParamSpec('exclude', ['/gerotor/tsa/*/waveform', '/gerotor/tsa/*/order_spectrum'], '', 'Topics not recorded (fnmatch patterns)'),
        ParamSpec('split_size_mb', 0.0, 'MiB', 'Start a new bag part after this size (0 = never)', 0.0, 1e6),
        ParamSpec('split_duration_s', 0.0, 's', 'Start a new bag part after this duration (0 = never)', 0.0, 1e7),
        ParamSpec('discovery_period_s', 0.25, 's', 'How often new matching topics are looked for', 0.01, 60.0),
        ParamSpec('pump_id', '', '', "Pump recorded, written to the bag's metadata custom_data (gerotor fleet's pump)"),
        ParamSpec('rig_id', '', '', "Rig recorded on, written to the bag's metadata custom_data"),
    ]
)  # fmt: skip


PLAYER_SPECS = ParamSet(
    [
        ParamSpec('bag', 'bags/gerotor', '', 'Bag directory to play'),
        ParamSpec('rate', 1.0, '', 'Playback speed relative to the recording', 0.01, 1000.0),
        ParamSpec(
            'start_offset_s', 0.0, 's', 'Skip this much of the bag from its start', 0.0, 1e7
        ),
        ParamSpec('loop', False, '', 'Start again at the end'),
        ParamSpec('publish_clock', False, '', 'Publish /clock with the bag time'),
        ParamSpec('topics', ['*'], '', 'Topics to play (fnmatch patterns)'),
        ParamSpec(
            'wait_for_subscribers',
            0,
            '',
            'Start only when daq/frames has this many subscribers (at most 30 s)',
            0,
            1000,
        ),
    ]
)
