# Healthy pump at the 700 rpm design point: full contact, no fluctuation, no cavitation.
/**/sim_rig:
  ros__parameters:
    input_speed_rpm: 700.0
    cavitation_enabled: false
    model:
      fluctuation_factor: 0.0
      ste_scale: 0.5
