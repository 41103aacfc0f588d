# A lab recording: a TDMS file of LabVIEW with group 'rig' (WAV: column numbers and units per
# full scale; CSV: column names, a time_s column or sample_rate_hz).
/**/daq:
  ros__parameters:
    backend: file
    file: recordings/pump_700rpm.tdms
    sample_rate_hz: 0.0
    channel_map: ['accel_x:m/s^2:rig/accel_x', 'mic:Pa:rig/mic', 'tach:V:rig/tach']
    rate_factor: 1.0
