name: digging_pi
description: >
  A digging-like pass: the bucket is pulled toward the machine (V_x = -25 mm/s) while it
  dips (V_z = -10 mm/s) and then curls (Omega = +0.3 rad/s) at the end, against a
  resisting soil force at the tip that ramps up to 10 N opposing the drag (+x) and 4 N
  pushing up (+z). Baseline: Gamma-inverse feed-forward plus PI on each cylinder's velocity
  (kp = 10 per m/s, ki = 200 per m, the middle of a 3x3 grid on levelling_pi_0kg). 0.2 kg in
  the bucket.
plant:
  kind: excavator
  payload_mass: 0.2 kg
  tip_force:
    x: {kind: piecewise, times: [0.0, 1.5, 2.5, 5.0, 5.5], values: [0.0, 0.0, 10.0, 10.0, 0.0]}
    z: {kind: piecewise, times: [0.0, 1.5, 2.5, 5.0, 5.5], values: [0.0, 0.0, 4.0, 4.0, 0.0]}
controller:
  kind: valve_pi
  kp: 10.0
  ki: 200.0
reference:
  kind: first_order
  time_constant: 0.04
  discretization: exact
inputs:
  vx: {kind: piecewise, times: [0.0, 1.0, 1.5, 5.0, 5.5], values: [0.0, 0.0, -0.025, -0.025, 0.0]}
  vz: {kind: piecewise, times: [0.0, 1.0, 1.5, 3.0, 3.5], values: [0.0, 0.0, -0.01, -0.01, 0.0]}
  omega: {kind: piecewise, times: [0.0, 5.0, 5.3, 6.0, 6.3], values: [0.0, 0.0, 0.3, 0.3, 0.0]}
period: 20 ms
duration: 7.0
metrics:
  transient: 0.0
  tolerance: {vx: 2 mm/s, vz: 2 mm/s, omega: 0.002 rad/s}
  final_window: 0.5
  max_abs_error: {vx: 0.5 m/s, vz: 0.5 m/s, omega: 0.5 rad/s}
