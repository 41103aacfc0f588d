# Large torque fluctuation at 700 rpm: the drag torque reverses every chamber passage and
# the teeth hit both flanks (double-sided backlash impacts).
/**/sim_rig:
  ros__parameters:
    input_speed_rpm: 700.0
    model:
      fluctuation_factor: 4.0
      ste_scale: 0.5
