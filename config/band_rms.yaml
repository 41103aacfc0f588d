# band_rms: per-channel band RMS and A-weighted level (see docs/nodes.md, "band_rms").
/**/band_rms:
  ros__parameters:
    frame_duration_s: 0.16
    update_period_s: 0.16
    band_split_hz: 3000.0
    extra_bands_hz: [3000.0, 8000.0]
    window: hann
    a_weighted_channels: [mic]
    exclude_channels: [tach]
