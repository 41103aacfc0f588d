# encoder: defaults of every parameter (docs/nodes.md, "encoder").
/**/encoder:
  ros__parameters: {source: tach, tach_channel: tach, pulses_per_rev: 1, tach_low_v: 1.5, tach_high_v: 3.5, serial_port: /dev/ttyUSB0, serial_baud: 115200, counts_per_rev: 4096, counter: Dev1/ctr0, encoder_lines: 1024,
    sample_clock: /Dev1/ai/SampleClock, rate_hz: 1000.0}
