# Run-up 700 -> 3000 rpm in 30 s after 2 s at 700 rpm (the study's ramp speed case).
/**/sim_rig:
  ros__parameters:
    input_speed_rpm: 700.0
    ramp_end_rpm: 3000.0
    ramp_start_s: 2.0
    ramp_duration_s: 30.0
    model:
      ste_scale: 0.5
