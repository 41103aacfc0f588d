# daq: defaults of every parameter (docs/nodes.md, "daq").
/**/daq:
  ros__parameters:
    backend: file
    channel_map: ['accel_x:m/s^2:0:1.0', 'tach:V:1:1.0']
    file: recording.wav
    sample_rate_hz: 51200.0
    block_size: 1024
    rate_factor: 1.0
    loop: false
    device: ''
    frame_id: pump_housing
    wait_for_subscribers: 0
