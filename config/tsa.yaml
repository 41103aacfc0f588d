# tsa: defaults of every parameter (docs/nodes.md, "tsa").
/**/tsa:
  ros__parameters:
    channels: [accel_x, accel_y, mic]
    angle_source: auto
    speed_rpm: 0.0
    tacholess_order: 0.0
    max_speed_rpm: 6000.0
    tach_channel: tach
    pulses_per_rev: 1
    tach_low_v: 1.5
    tach_high_v: 3.5
    teeth: [36, 31, 24]
    rotor_lobes: 4
    samples_per_rev: 1024
    tsa_revs: 16
    tsa_mode: block
    min_speed_rpm: 600.0
    frame_s: 0.32
    mesh_high_hz: 10000.0
    sidebands: 0
    publish_waveforms: true
