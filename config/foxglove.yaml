# foxglove: defaults of every parameter (docs/nodes.md, "foxglove").
/**/foxglove:
  ros__parameters:
    host: 127.0.0.1
    port: 8765
    update_period_s: 0.25
    waveform_points: 512
    spectrum_samples: 8192
    spectrum_max_hz: 12000.0
