name: levelling_pi_0kg
description: >
  Paper Figs. 11-12: coordinated motion, V_z = 0, Omega = 0 and a V_x profile: a horizontal
  bucket stroke out (+40 mm/s) and back (-40 mm/s), like a levelling pass. Joystick layer
  (inverse Jacobian, eq 18) -> cylinder velocity set points -> baseline: Gamma inverse feed-forward plus PI on the cylinder velocity error
  (kp = 10 per m/s, ki = 200 per m: the middle of a 3x3 grid, see the README)
  at T = 0.02 s (50 Hz PWM), desired velocity dynamics first order with 0.04 s (two PWM frames; the
  report's sweep of 0.03-0.2 s shows the errors growing with it); only the
  displacement sensors are measured. Empty bucket.
plant:
  kind: excavator
  payload_mass: 0.0 kg
controller:
  kind: valve_pi
  kp: 10.0
  ki: 200.0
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
