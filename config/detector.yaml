# detector: defaults of every parameter (docs/nodes.md, "detector").
/**/detector:
  ros__parameters:
    channel: accel_x
    stale_after_s: 1.0
    flat_threshold: 1.0e-06
    clip_level: 1000000.0
    fault_blocks: 3
    baseline_file: ''
    flat_ratio: 0.001
    stuck_fraction: 0.02
    spike_blocks: 4
    max_accel_m_s2: 500000.0
    max_sound_pa: 20000.0
    cavitation: {indicator: hf_cavitation_index, enabled: true, alert: 0.06, danger: 0.2, hysteresis: 0.2,
      enter_delay_s: 0.6, leave_delay_s: 2.0, min_speed_rpm: 0.0, max_speed_rpm: 100000.0,
      latch: false, baseline_s: 0.0,
      baseline_alert: 2.0, baseline_danger: 4.0}
    backlash_impact: {indicator: hf_impact_index, enabled: true, alert: 0.08, danger: 0.2, hysteresis: 0.2,
      enter_delay_s: 0.6, leave_delay_s: 2.0, min_speed_rpm: 0.0, max_speed_rpm: 100000.0,
      latch: false, baseline_s: 0.0,
      baseline_alert: 2.0, baseline_danger: 4.0}
