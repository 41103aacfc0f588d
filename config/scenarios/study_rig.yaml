# The study's test rig as the checklist (`gerotor model checklist`) emulates it: the pump
# driven through a flexible coupling by an induction motor (speed dips with the load), the
# chamber pressure ripple not a pure sine, a local error zone of about three teeth on the
# input gear (the once-per-revolution burst of the study's input-shaft TSA), and
# cavitation above 2500 rpm: bubble-collapse bursts and a growing torque fluctuation.
/**/sim_rig:
  ros__parameters:
    input_speed_rpm: 700.0
    channels: [accel_x, mic, tach]
    cavitation_enabled: true
    cavitation_onset_rpm: 2500.0
    cavitation_scale_rpm: 150.0
    model:
      drive_mode: motor
      fluctuation_factor: 0.5
      drag_waveform: harmonic5
      cavitation_onset_rpm: 2500.0
      cavitation_scale_rpm: 300.0
      ste_modulation_depth: [0.5, 0.0, 0.0]
      ste_modulation_width_teeth: 3.0
