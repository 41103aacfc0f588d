# sim_rig: simulated pump + rig (docs/nodes.md, "sim_rig"). Defaults of every parameter.
/**/sim_rig:
  ros__parameters:
    sample_rate_hz: 51200.0
    block_size: 1024
    channels: [accel_x, accel_y, mic, tach]
    frame_id: pump_housing
    rate_factor: 1.0
    duration_s: 0.0
    seed: 0
    input_speed_rpm: 700.0
    ramp_end_rpm: 0.0
    ramp_start_s: 0.0
    ramp_duration_s: 10.0
    encoder_rate_hz: 500.0
    publish_truth: true
    wait_for_subscribers: 0
    accel_noise_m_s2: 0.005
    quantise: false
    mic_gain_pa_per_m_s2: 0.0082
    housing_mass_kg: 4.0
    housing_modes_hz: [3200.0, 4800.0, 6500.0]
    housing_mode_damping: 0.03
    tach_pulse_rev: 0.03
    encoder_lines: 1024
    cavitation_enabled: false
    cavitation_amplitude_m_s2: 10.0
    cavitation_onset_rpm: 2500.0
    cavitation_scale_rpm: 300.0
    model:
      teeth_input: 36
      teeth_idler: 31
      teeth_output: 24
      rotor_lobes: 4
      module_m: 0.002
      pressure_angle_deg: 20.0
      face_width_m: 0.012
      bore_input_m: 0.02
      bore_idler_m: 0.016
      bore_output_m: 0.015
      young_modulus_pa: 206000000000.0
      poisson_ratio: 0.3
      density_kg_m3: 7850.0
      motor_inertia_kg_m2: 0.0055
      pump_inertia_kg_m2: 8.0e-05
      input_shaft_stiffness_nm_rad: 10400.0
      coupling_stiffness_nm_rad: 3500.0
      pump_shaft_stiffness_nm_rad: 5970.0
      damping_ratio_mesh12: 0.07
      damping_ratio_mesh23: 0.07
      damping_ratio_input_shaft: 0.07
      damping_ratio_pump_shaft: 0.07
      half_backlash_12_m: 0.00025
      half_backlash_23_m: 0.00025
      gated_damping: false
      stiffness_model: fourier
      stiffness_harmonics: 10
      lanczos_sigma: false
      accuracy_grade: 7
      ste_scale: 1.0
      ste_weights: [1.0, 0.4, 0.2]
      eccentricity_scale: 0.0
      runout_um: [0.0, 0.0, 0.0]
      ste_modulation_depth: [0.0, 0.0, 0.0]
      ste_modulation_width_teeth: 0.0
      mesh_phase_offset: 0.37
      drag_torque_nm: 3.0
      fluctuation_factor: 0.0
      lambda_definition: pp_over_mean
      drag_waveform: sine
      cavitation_onset_rpm: 0.0
      cavitation_scale_rpm: 400.0
      drive_mode: kinematic
      motor_slope_nm_s_rad: 3.0
