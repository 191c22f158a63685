name: levelling_dt_tdc_servo_payload
description: >
  The levelling pass of levelling_dt_tdc_crossing_payload with two more extras beyond the paper:
  the dead-zone crossing parks a standing cylinder that nothing is asked of at the middle of
  its identified dead zone, and the per-cylinder DT-TDC has a 40 ms first-order model of the
  valve servos, which predicts the spool for the delta estimate and leads the command so that
  the predicted spool reaches the law's within one period. Elsewhere the law is the paper's
  (K = 0). A 0.2 kg payload in the bucket.
plant:
  kind: excavator
  payload_mass: 0.2 kg
controller:
  kind: dt_tdc
  crossing: {rate: 1.0, margin: 0.1, motion_threshold: 5.0e-4, park: true}
  servo_model: {time_constant: 40 ms}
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
