# NI-DAQmx (e.g. a cDAQ NI 9234: 4 IEPE inputs, 51.2 kS/s): two housing accelerometers
# (10.2 mV/(m/s^2)), a microphone (50 mV/Pa) and the tach on the fourth input.
/**/daq:
  ros__parameters:
    backend: nidaqmx
    sample_rate_hz: 51200.0
    block_size: 1024
    channel_map: ['accel_x:m/s^2:cDAQ1Mod1/ai0:1:10.2', 'accel_y:m/s^2:cDAQ1Mod1/ai1:1:10.2', 'mic:Pa:cDAQ1Mod1/ai2:1:50', 'tach:V:cDAQ1Mod1/ai3']
