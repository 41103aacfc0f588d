# The study's test rig as the checklist (`gerotor model checklist`) emulates it: gears
# better than their tolerance (typical grade-7 error, half the ISO value), the pump driven
# through the flexible coupling by an induction motor (the speed dips with the load), a
# chamber pressure ripple that is not a pure sine, an eccentric input gear (its tooth
# errors grow and shrink once per revolution: the study's input-shaft TSA burst) and
# cavitation above 2500 rpm: bubble-collapse bursts and a growing torque fluctuation.
/**/sim_rig:
  ros__parameters:
    input_speed_rpm: 700.0
    channels: [accel_x, mic, tach]
    cavitation_enabled: true
    mic_gain_pa_per_m_s2: 0.0168
    # The study names 3-8 kHz housing resonances, not their values: the first one above the
    # 3 kHz band split and damped by the oil-filled casting.
    housing_modes_hz: [3600.0, 4800.0, 6500.0]
    housing_mode_damping: 0.06
    cavitation_onset_rpm: 2500.0
    cavitation_scale_rpm: 150.0
    model:
      drive_mode: motor
      ste_scale: 0.5
      fluctuation_factor: 0.5
      drag_waveform: harmonic5
      cavitation_onset_rpm: 2500.0
      cavitation_scale_rpm: 300.0
      ste_modulation_depth: [0.5, 0.0, 0.0]
