# A USB sound card: input 1 an accelerometer through an IEPE conditioner (full scale of the
# card = 500 m/s^2 after the conditioner gain), input 2 a measurement microphone
# (full scale = 20 Pa). Calibrate the scales with a shaker / a 94 dB calibrator.
/**/daq:
  ros__parameters:
    backend: sounddevice
    sample_rate_hz: 48000.0
    block_size: 1024
    device: ''
    channel_map: ['accel_x:m/s^2:0:500', 'mic:Pa:1:20']
