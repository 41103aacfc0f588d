# Cavitation onset at high speed: 2000 rpm for 5 s, then a 5 s ramp to 3000 rpm. Above
# 2500 rpm bubble-collapse bursts and the drag-torque fluctuation grow sharply.
/**/sim_rig:
  ros__parameters:
    input_speed_rpm: 2000.0
    ramp_end_rpm: 3000.0
    ramp_start_s: 5.0
    ramp_duration_s: 5.0
    cavitation_enabled: true
    cavitation_onset_rpm: 2500.0
    cavitation_scale_rpm: 150.0
    model:
      fluctuation_factor: 0.5
      cavitation_onset_rpm: 2500.0
      cavitation_scale_rpm: 300.0
      ste_scale: 0.5
