name: fig1_continuous_tdc
description: >
  Paper Fig. 1, continuous-time TDC (Youcef-Toumi & Ito) with time delay L = 0.05 s on
  x' = cos(x) + u + d(t), cos(x) unknown to the controller, d a 0.5 step at t = 0.5 s,
  reference model x_m' = -x_m + r, r = 1. The law runs on a 0.5 ms grid, fine enough to
  stand for continuous time; it converges and rejects the disturbance.
plant:
  kind: first_order
  x0: 0.0
  disturbance: {kind: step, time: 0.5, final: 0.5}
controller:
  kind: continuous_tdc
  delay: 0.05
reference:
  kind: first_order
  time_constant: 1.0
  discretization: exact
inputs:
  x: {kind: step, time: 0.0, final: 1.0}
period: 0.0005
duration: 5.0
metrics:
  transient: 1.5
  tolerance: 0.01
  final_window: 1.0
