name: hold_payload
description: >
  Hold test: every joystick command zero for 10 s with a 0.2 kg payload in the bucket,
  DT-TDC velocity loops on. A flow-fed cylinder integrates flow into stroke, so with the
  valves closed the bucket must not move (no sag under gravity or payload).
plant:
  kind: excavator
  payload_mass: 0.2 kg
controller:
  kind: dt_tdc
reference:
  kind: first_order
  time_constant: 0.04
  discretization: exact
inputs:
  vx: {kind: constant, value: 0.0}
  vz: {kind: constant, value: 0.0}
  omega: {kind: constant, value: 0.0}
period: 20 ms
duration: 10.0
metrics:
  transient: 0.0
  tolerance: {vx: 1 mm/s, vz: 1 mm/s, omega: 0.001 rad/s}
  final_window: 1.0
  max_abs_error: {vx: 0.5 m/s, vz: 0.5 m/s, omega: 0.5 rad/s}
