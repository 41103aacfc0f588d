"""Parameter spec of the live-view bridge (``foxglove``)."""

from __future__ import annotations

from gerotor_ros.core.params import ParamSet, ParamSpec

FOXGLOVE_SPECS = ParamSet(
    [
        ParamSpec('host', '127.0.0.1', '', 'Address the WebSocket server listens on (0.0.0.0: every interface)'),
        ParamSpec('port', 8765, '', 'WebSocket port (Foxglove: open ws://HOST:PORT)', 0, 65535),
        ParamSpec('update_period_s', 0.25, 's', 'Time between two waveform and spectrum updates per channel', 0.02, 60.0),
        ParamSpec('waveform_points', 512, '', 'Points of the decimated waveform of each update (min/max pairs)', 16, 65536),
        ParamSpec('spectrum_samples', 8192, '', "Samples of each update's Hann amplitude spectrum", 256, 1048576),
        ParamSpec('spectrum_max_hz', 12000.0, 'Hz', 'Highest frequency sent of each spectrum', 10.0, 1e7),
    ]
)  # fmt: skip
