# detector: defaults of every parameter (README, "detector").
/**/detector:
  ros__parameters:
    channel: accel_x
    stale_after_s: 1.0
    flat_threshold: 1.0e-06
    clip_level: 1000000.0
    fault_blocks: 3
    cavitation: {indicator: envelope_pump_line, alert: 110.0, danger: 220.0, hysteresis: 0.2,
      enter_delay_s: 0.6, leave_delay_s: 2.0, min_speed_rpm: 1500.0, max_speed_rpm: 100000.0,
      latch: false, baseline_s: 0.0}
    backlash_impact: {indicator: kurtosis, alert: 5.0, danger: 9.0, hysteresis: 0.2,
      enter_delay_s: 0.6, leave_delay_s: 2.0, min_speed_rpm: 0.0, max_speed_rpm: 100000.0,
      latch: false, baseline_s: 0.0}
