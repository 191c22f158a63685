name: levelling_dt_tdc_crossing_payload
description: >
  The levelling pass of levelling_dt_tdc_payload (paper Figs. 11-12) with the per-cylinder
  DT-TDC's dead-zone crossing, an extra beyond the paper: a cylinder started from standstill
  gets a command ramped at 1 /s from 0.1 inside the identified dead-zone edge until it is
  seen moving (0.5 mm/s), then the DT-TDC takes over from the spool a 40 ms servo model
  predicts. Elsewhere the law is the paper's (K = 0). A 0.2 kg payload in the bucket.
plant:
  kind: excavator
  payload_mass: 0.2 kg
controller:
  kind: dt_tdc
  crossing: {rate: 1.0, margin: 0.1, motion_threshold: 5.0e-4, servo_time_constant: 0.04}
reference:
  kind: first_order
  time_constant: 0.04
  discretization: exact
inputs:
  vx:
    kind: piecewise
    times: [0.0, 1.0, 1.5, 3.5, 4.0, 5.0, 5.5, 7.5, 8.0]
    values: [0.0, 0.0, 0.04, 0.04, 0.0, 0.0, -0.04, -0.04, 0.0]
  vz: {kind: constant, value: 0.0}
  omega: {kind: constant, value: 0.0}
period: 20 ms
duration: 9.0
metrics:
  transient: 0.0
  tolerance: {vx: 2 mm/s, vz: 2 mm/s, omega: 0.002 rad/s}
  final_window: 0.5
  max_abs_error: {vx: 0.5 m/s, vz: 0.5 m/s, omega: 0.5 rad/s}
