name: fig2_dt_tdc_T004
description: >
  Paper Fig. 2, the discrete-time TDC (general form, eqs 2, 5, 6) with f = 0, B = 1,
  desired trajectory x_d' = -x_d + r sampled exactly (a = exp(-T)), K = 0, at T = 0.04 s:
  u(k) = u(k-1) - [x(k) - x(k-1)]/T + (1 - a)[r(k) - x(k)]/T. Same plant and disturbance
  as Fig. 1; it converges and rejects the disturbance.
plant:
  kind: first_order
  x0: 0.0
  disturbance: {kind: step, time: 0.5, final: 0.5}
controller:
  kind: dt_tdc
reference:
  kind: first_order
  time_constant: 1.0
  discretization: exact
inputs:
  x: {kind: step, time: 0.0, final: 1.0}
period: 0.04
duration: 8.0
metrics:
  transient: 2.0
  tolerance: 0.01
  final_window: 1.0
