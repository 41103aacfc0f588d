# recorder: defaults of every parameter (docs/nodes.md, "recorder").
/**/recorder:
  ros__parameters:
    output: bags/gerotor
    storage: mcap
    append: false
    topics: [/gerotor/daq/*, /gerotor/encoder/*, /gerotor/sim/*, /gerotor/monitor/*, /gerotor/band_rms/*, /gerotor/tsa/*, /gerotor/alerts, /diagnostics]
    exclude: [/gerotor/tsa/*/waveform, /gerotor/tsa/*/order_spectrum]
    split_size_mb: 0.0
    split_duration_s: 0.0
    discovery_period_s: 0.25
    pump_id: ''
    rig_id: ''
